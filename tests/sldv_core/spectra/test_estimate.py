"""Readings from time series against known systems: H1 and coherence by Welch, a sine's amplitude by a fit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from sldv_core.exceptions import InputError, NonFiniteError, ShapeMismatchError
from sldv_core.spectra import h1_spectrum, sine_spectrum

FS = 2048.0


def fir_system(rng, n=2**16):
    """A reference of white noise through a known FIR filter: H is the filter's response."""
    taps = np.array([0.5, 1.0, -0.3, 0.2])
    ref = rng.standard_normal(n)
    resp = signal.lfilter(taps, [1.0], ref)
    return ref, resp, taps


def test_h1_is_the_systems_response_and_noise_on_the_response_averages_out():
    rng = np.random.default_rng(11)
    ref, resp, taps = fir_system(rng)
    noisy = resp + 0.3 * rng.standard_normal(resp.size)
    lines = np.array([64.0, 200.0, 512.0, 900.0])
    est = h1_spectrum(noisy, ref, sample_rate_hz=FS, frequencies_hz=lines, segment=1024)
    np.testing.assert_allclose(est.frequency_hz, lines)  # on bins of 2 Hz
    _, truth = signal.freqz(taps, worN=lines, fs=FS)
    h1 = est.values
    # With 127 averages and coherence ~0.9, H1's relative random error is about
    # sqrt((1 - coh) / (2 coh averages)) ~ 2 %; 8 % is 4 of those.
    np.testing.assert_allclose(h1, truth, rtol=0.08)
    expected_coh = np.abs(truth) ** 2 / (np.abs(truth) ** 2 + 0.3**2)
    np.testing.assert_allclose(est.coherence, expected_coh, atol=0.05)
    assert est.details["averages"] == 1 + (ref.size - 1024) // 512
    assert "hann window, 1024 samples a segment (2 Hz lines), 50% overlap, 127 averages" in est.describe()


def test_a_sine_read_through_h1_has_its_peak_amplitude_and_phase_relative_to_the_reference():
    t = np.arange(2**15) / FS
    ref = 2.0 * np.cos(2 * np.pi * 100 * t + 0.4)
    resp = 7.0 * np.cos(2 * np.pi * 100 * t + 0.4 + 1.1)  # 1.1 rad ahead of the reference
    est = h1_spectrum(resp, ref, sample_rate_hz=FS, frequencies_hz=[100.0], segment=2048)
    assert abs(est.values[0] * est.details["reference_amplitude"][0]) == pytest.approx(7.0, rel=1e-9)
    assert abs(est.values[0]) == pytest.approx(3.5, rel=1e-9)
    assert np.angle(est.values[0]) == pytest.approx(1.1, abs=1e-9)
    assert est.coherence[0] == pytest.approx(1.0, abs=1e-9)


def test_readings_from_two_records_at_different_times_agree_in_phase():
    # The point of a reference: two heads record at different times, so the excitation's phase
    # differs between records, but H1 over the reference does not.
    rng = np.random.default_rng(5)
    t = np.arange(2**14) / FS
    values = []
    for start_phase in (0.0, 2.3):
        ref = np.cos(2 * np.pi * 80 * t + start_phase) + 0.01 * rng.standard_normal(t.size)
        resp = 3.0 * np.cos(2 * np.pi * 80 * t + start_phase - 0.7)
        h1 = h1_spectrum(resp, ref, sample_rate_hz=FS, frequencies_hz=[80.0], segment=2048)
        values.append(h1.values[0] * h1.details["reference_amplitude"][0])
        values.append(sine_spectrum(resp, sample_rate_hz=FS, frequency_hz=80.0, reference=ref).values[0])
    np.testing.assert_allclose(values, 3.0 * np.exp(-0.7j), rtol=2e-3)


@settings(max_examples=40, deadline=None)
@given(
    amplitude=st.floats(0.01, 1e3),
    phase=st.floats(-3.1, 3.1),
    frequency=st.floats(5.0, 900.0),
    periods=st.floats(3.3, 50.0),
)
def test_sine_fit_recovers_amplitude_and_phase_without_leakage(amplitude, phase, frequency, periods):
    n = max(16, int(periods * FS / frequency))
    t = np.arange(n) / FS
    x = amplitude * np.cos(2 * np.pi * frequency * t + phase) + 0.25 * amplitude  # offset: fitted away
    v = sine_spectrum(x, sample_rate_hz=FS, frequency_hz=frequency).values[0]
    # A least-squares fit of an exact model: the error is rounding, amplified by the
    # conditioning of the 3-column basis over a few periods.
    assert abs(v - amplitude * np.exp(1j * phase)) < 1e-8 * amplitude


def test_sine_fit_in_noise_is_within_its_standard_error():
    rng = np.random.default_rng(2)
    t = np.arange(8192) / FS
    sigma = 0.5
    x = 2.0 * np.cos(2 * np.pi * 45 * t - 0.2) + sigma * rng.standard_normal(t.size)
    est = sine_spectrum(x, sample_rate_hz=FS, frequency_hz=45)
    # Each quadrature's standard error is sigma * sqrt(2 / n).
    assert abs(est.values[0] - 2.0 * np.exp(-0.2j)) < 4 * sigma * np.sqrt(2 / t.size)
    assert np.isnan(est.coherence[0])
    assert est.describe() == "sine fit at 45 Hz over 4 s (8192 samples), phase relative to the record's start"


@pytest.mark.parametrize(
    "call, error, message",
    [
        (
            lambda x, r: h1_spectrum(x[:100], r, sample_rate_hz=FS, frequencies_hz=[10]),
            ShapeMismatchError,
            "response has 100 samples and reference 4096",
        ),
        (
            lambda x, r: h1_spectrum(x, r, sample_rate_hz=FS, frequencies_hz=[1500]),
            InputError,
            "frequency 1500 Hz is outside (0, 1024) Hz",
        ),
        (
            lambda x, r: h1_spectrum(x, r, sample_rate_hz=FS, frequencies_hz=[10], segment=4),
            InputError,
            "segment must be 8 to 4096 samples",
        ),
        (
            lambda x, r: h1_spectrum(x, r, sample_rate_hz=FS, frequencies_hz=[10], overlap=1.0),
            InputError,
            "overlap must be in [0, 1)",
        ),
        (
            lambda x, r: h1_spectrum(x, r, sample_rate_hz=FS, frequencies_hz=[10], window="nope"),
            InputError,
            "window 'nope'",
        ),
        (
            lambda x, r: h1_spectrum(x, np.zeros_like(r), sample_rate_hz=FS, frequencies_hz=[10]),
            InputError,
            "the reference has no signal at 10 Hz",
        ),
        (
            lambda x, r: h1_spectrum(x, r, sample_rate_hz=0, frequencies_hz=[10]),
            InputError,
            "sample_rate_hz must be positive",
        ),
        (
            lambda x, r: sine_spectrum(np.where(np.arange(x.size) == 7, np.nan, x), sample_rate_hz=FS, frequency_hz=10),
            NonFiniteError,
            "response contains NaN",
        ),
        (
            lambda x, r: sine_spectrum(x[:20], sample_rate_hz=FS, frequency_hz=10),
            InputError,
            "the record holds 0.098 periods of 10 Hz",
        ),
        (
            lambda x, r: sine_spectrum(x, sample_rate_hz=FS, frequency_hz=10, reference=np.ones_like(r)),
            InputError,
            "the reference has no 10 Hz component",
        ),
        (
            lambda x, r: sine_spectrum(x[:5], sample_rate_hz=FS, frequency_hz=10),
            InputError,
            "response needs at least 8 samples; got 5",
        ),
    ],
)
def test_bad_series_give_one_line_errors(call, error, message):
    rng = np.random.default_rng(0)
    x, r = rng.standard_normal(4096), rng.standard_normal(4096)
    with pytest.raises(error) as info:
        call(x, r)
    assert message in str(info.value)
    assert "\n" not in str(info.value)
