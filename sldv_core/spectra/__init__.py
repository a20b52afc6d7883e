"""Readings from time series: H1 over a reference channel, or the amplitude of a steady sine.

The modules inside are private; these are the public names (``sldv_core.spectra.X``).
"""

from ._estimate import SpectrumEstimate, h1_spectrum, sine_spectrum

__all__ = ["SpectrumEstimate", "h1_spectrum", "sine_spectrum"]
