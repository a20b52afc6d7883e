"""Readings from time series: H1 over a reference channel by Welch averaging, or a steady sine's amplitude.

An instrument that records time series (a single-point LDV on a DAQ, a roving test) gives
no phase reference of its own between one reading and the next. Dividing by a reference
sensor's channel, recorded at the same time, makes readings taken at different times
phase-consistent, which fusing several heads needs. Both estimators return a
:class:`SpectrumEstimate`, whose ``values`` are peak complex amplitudes in the response's
units with the phase relative to the reference: ``x(t) = Re(V exp(2 pi i f t))``, the
convention of a campaign's readings (``docs/models.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal

from ..exceptions import InputError, ShapeMismatchError
from ..validation import as_array, positive

__all__ = ["SpectrumEstimate", "h1_spectrum", "sine_spectrum"]


@dataclass(frozen=True)
class SpectrumEstimate:
    """Complex readings at chosen frequency lines, with how they were estimated.

    Parameters
    ----------
    frequency_hz : numpy.ndarray, shape (n_lines,)
        The lines actually estimated (Welch: the nearest bins to those asked for).
    values : numpy.ndarray of complex, shape (n_lines,)
        A sine fit: the peak complex amplitude at each line, in the response's units, phase
        relative to the reference (or to the start of the record when there is none). H1: the
        response per unit of the reference at each line.
    coherence : numpy.ndarray, shape (n_lines,)
        Ordinary coherence between reference and response at each line (0 to 1); NaN for
        a sine fit without a reference.
    method : str
        ``"H1 (Welch)"`` or ``"sine fit"``.
    details : dict
        What the estimate rests on: window, segment length, overlap and number of averages
        (Welch), or the record length and residual (sine fit); the report states them.
    """

    frequency_hz: np.ndarray
    values: np.ndarray
    coherence: np.ndarray
    method: str
    details: dict = field(default_factory=dict)

    def describe(self) -> str:
        """One line stating the estimator and its settings, as a report shows it.

        Returns
        -------
        str
            The line.

        Examples
        --------
        >>> import numpy as np
        >>> t = np.arange(4096) / 1024.0
        >>> ref = np.cos(2 * np.pi * 40 * t)
        >>> print(sine_spectrum(2 * ref, sample_rate_hz=1024, frequency_hz=40, reference=ref).describe())
        sine fit at 40 Hz over 4 s (4096 samples), phase relative to the reference
        """
        d = self.details
        if self.method == "sine fit":
            ref = "relative to the reference" if d["reference"] else "relative to the record's start"
            return (
                f"sine fit at {d['frequency_hz']:g} Hz over {d['duration_s']:g} s ({d['samples']} samples), phase {ref}"
            )
        return (
            f"H1 over the reference (per unit of it), Welch: {d['window']} window, {d['segment']} samples a segment "
            f"({d['resolution_hz']:.3g} Hz lines), {d['overlap']:.0%} overlap, {d['averages']} averages"
        )


def _series(value: ArrayLike, name: str) -> np.ndarray:
    x = as_array(value, name, ndim=1)
    if x.size < 8:
        raise InputError(f"{name} needs at least 8 samples; got {x.size}")
    return x


def _lines(frequencies_hz: ArrayLike, nyquist: float) -> np.ndarray:
    f = np.atleast_1d(as_array(frequencies_hz, "frequencies_hz"))
    if f.ndim != 1 or f.size == 0:
        raise InputError("frequencies_hz must be one or more frequencies")
    bad = np.flatnonzero((f <= 0) | (f >= nyquist))
    if bad.size:
        raise InputError(
            f"frequency {f[bad[0]]:g} Hz is outside (0, {nyquist:g}) Hz, the range that this sample rate resolves"
        )
    return f


def h1_spectrum(
    response: ArrayLike,
    reference: ArrayLike,
    *,
    sample_rate_hz: float,
    frequencies_hz: ArrayLike,
    segment: int | None = None,
    window: str = "hann",
    overlap: float = 0.5,
) -> SpectrumEstimate:
    """Estimate readings as H1 over a reference channel by Welch averaging.

    ``H1 = G_rx / G_rr``, the cross-spectrum of reference ``r`` and response ``x`` over the
    reference's auto-spectrum, both averaged over overlapping windowed segments: the
    response per unit of the reference, with its phase relative to the reference. Readings
    taken at different times over the same reference are then on one scale and one phase,
    which fusing needs, and the fused ODS is per unit of the reference (a transmissibility
    ODS). Noise on the response averages out of H1; noise on the reference biases it low,
    which the coherence shows. The reference's own peak amplitude at each line is kept in
    ``details["reference_amplitude"]``, to scale the readings to a reference level if wanted.

    Parameters
    ----------
    response, reference : array_like, shape (n_samples,)
        The two channels, sampled together.
    sample_rate_hz : float
        Samples per second.
    frequencies_hz : array_like, shape (n_lines,)
        The lines wanted; each is estimated at the nearest bin of the segment's resolution.
    segment : int, optional
        Samples per segment (default: a quarter of the record, at least 8 averages with the
        default overlap). The line spacing is ``sample_rate_hz / segment``.
    window : str, default "hann"
        Any window :func:`scipy.signal.get_window` knows.
    overlap : float, default 0.5
        Fraction of a segment that the next one overlaps, in [0, 1).

    Returns
    -------
    SpectrumEstimate
        Readings, coherence and the averaging used.

    Raises
    ------
    InputError
        Channels of different lengths, too short, non-finite, or a line outside the
        band the sample rate resolves.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> ref = rng.standard_normal(2**15)
    >>> resp = 3.0 * np.roll(ref, 2)  # 3x the reference, 2 samples late
    >>> est = h1_spectrum(resp, ref, sample_rate_hz=1024, frequencies_hz=[64.0])
    >>> expected = 3.0 * np.exp(-2j * np.pi * 64 * 2 / 1024)  # the delay is a phase lag
    >>> bool(abs(est.values[0] - expected) < 0.01), bool(est.coherence[0] > 0.99)
    (True, True)
    """
    x = _series(response, "response")
    r = _series(reference, "reference")
    if x.size != r.size:
        raise ShapeMismatchError(f"response has {x.size} samples and reference {r.size}; they must be sampled together")
    fs = positive(sample_rate_hz, "sample_rate_hz")
    f_req = _lines(frequencies_hz, fs / 2)
    nper = int(segment) if segment is not None else max(8, x.size // 4)
    if not 8 <= nper <= x.size:
        raise InputError(f"segment must be 8 to {x.size} samples (the record); got {segment}")
    if not 0.0 <= float(overlap) < 1.0:
        raise InputError(f"overlap must be in [0, 1); got {overlap}")
    nover = int(round(float(overlap) * nper))
    kw = dict(fs=fs, window=window, nperseg=nper, noverlap=nover, scaling="spectrum", detrend=False)
    try:
        freqs, g_rx = signal.csd(r, x, **kw)  # conj(R) X: so G_rx / G_rr = X / R
    except ValueError as exc:  # an unknown window name
        raise InputError(f"window {window!r}: {exc}") from None
    _, g_rr = signal.welch(r, **kw)
    _, g_xx = signal.welch(x, **kw)
    idx = np.abs(freqs[None, :] - f_req[:, None]).argmin(axis=1)
    rr = g_rr[idx]
    if np.any(rr <= 0):
        i = int(np.flatnonzero(rr <= 0)[0])
        raise InputError(f"the reference has no signal at {freqs[idx[i]]:g} Hz, so H1 is undefined there")
    h1 = g_rx[idx] / rr
    coh = np.abs(g_rx[idx]) ** 2 / (rr * g_xx[idx])
    # scaling="spectrum" gives the mean square per bin (rms^2); a sine of peak A reads A^2 / 2.
    ref_amp = np.sqrt(2.0 * rr)
    averages = 1 + (x.size - nper) // (nper - nover)
    details = {
        "window": window,
        "segment": nper,
        "overlap": nover / nper,
        "averages": int(averages),
        "resolution_hz": fs / nper,
        "reference_amplitude": ref_amp,
    }
    return SpectrumEstimate(freqs[idx], h1, np.clip(coh, 0.0, 1.0), "H1 (Welch)", details)


def sine_spectrum(
    response: ArrayLike,
    *,
    sample_rate_hz: float,
    frequency_hz: float,
    reference: ArrayLike | None = None,
) -> SpectrumEstimate:
    """Estimate the reading of a steady sine by a least-squares fit at its known frequency.

    Fits ``x(t) = a cos(2 pi f t) + b sin(2 pi f t) + c`` and returns ``V = a - i b``, so that
    ``x(t) = Re(V exp(2 pi i f t)) + c``. Unlike a Fourier bin, the fit has no leakage when the
    record holds a non-integer number of periods.

    Parameters
    ----------
    response : array_like, shape (n_samples,)
        The response channel.
    sample_rate_hz : float
        Samples per second.
    frequency_hz : float
        The excitation frequency.
    reference : array_like, shape (n_samples,), optional
        A reference channel sampled with it: the phase is then relative to the reference's,
        and ``coherence`` is the share of both channels' variance the sine explains (their
        product).

    Returns
    -------
    SpectrumEstimate
        One line.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(1000) / 2000.0  # 0.5 s, 22.5 periods of 45 Hz
    >>> x = 4.0 * np.cos(2 * np.pi * 45 * t + 0.3)
    >>> v = sine_spectrum(x, sample_rate_hz=2000, frequency_hz=45).values[0]
    >>> round(float(abs(v)), 9), round(float(np.angle(v)), 9)
    (4.0, 0.3)
    """
    x = _series(response, "response")
    fs = positive(sample_rate_hz, "sample_rate_hz")
    f = float(_lines(frequency_hz, fs / 2)[0])
    t = np.arange(x.size) / fs
    if x.size * f / fs < 1.0:
        raise InputError(f"the record holds {x.size * f / fs:.2g} periods of {f:g} Hz; a sine fit needs at least one")
    basis = np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t), np.ones_like(t)])

    def fit(y: np.ndarray) -> tuple[complex, float]:
        coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
        resid = y - basis @ coef
        var = float(np.var(y))
        explained = 1.0 - float(np.var(resid)) / var if var > 0 else 0.0
        return complex(coef[0], -coef[1]), explained

    v, share = fit(x)
    coh = np.nan
    if reference is not None:
        r = _series(reference, "reference")
        if r.size != x.size:
            raise ShapeMismatchError(
                f"response has {x.size} samples and reference {r.size}; they must be sampled together"
            )
        vr, share_r = fit(r)
        if abs(vr) <= 1e-9 * float(np.max(np.abs(r))):  # nothing at f but rounding (or nothing at all)
            raise InputError(f"the reference has no {f:g} Hz component, so the phase cannot be taken from it")
        v = v * abs(vr) / vr  # phase relative to the reference's
        coh = max(0.0, share) * max(0.0, share_r)
    details = {
        "frequency_hz": f,
        "duration_s": x.size / fs,
        "samples": int(x.size),
        "reference": reference is not None,
        "explained": share,
    }
    return SpectrumEstimate(np.array([f]), np.array([v]), np.array([coh]), "sine fit", details)
