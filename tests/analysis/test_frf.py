"""Welch H1/H2 and coherence: against scipy, noise-bias closed forms and analytic FRFs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from analysis.frf import FrfError, coherence, frf, frf_with_coherence

FS = 1000.0
DURATION_S = 100.0
CHIRP_TOP_HZ = 10.0


def _chirp_force(amplitude_n: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """The rig's excitation: a linear chirp 0 -> 10 Hz over 100 s at 1 kHz, constant amplitude."""
    t = np.arange(round(DURATION_S * FS)) / FS
    return t, amplitude_n * np.sin(np.pi * CHIRP_TOP_HZ / DURATION_S * t**2)


def _mdof(masses: list[float], k: np.ndarray, c: np.ndarray):
    """State space (displacement of mass 0 over force on mass 0) and its analytic FRF in m/N."""
    m = np.diag(masses)
    n = len(masses)
    minv = np.linalg.inv(m)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ k, -minv @ c]])
    b = np.concatenate([np.zeros(n), minv[:, 0]])[:, None]
    out = np.zeros((1, 2 * n))
    out[0, 0] = 1.0

    def analytic(f_hz: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * f_hz
        return np.array([np.linalg.inv(k - wi**2 * m + 1j * wi * c)[0, 0] for wi in w])

    return signal.StateSpace(a, b, out, np.zeros((1, 1))), analytic


def _sdof(fn_hz: float, zeta: float, mass_kg: float = 35.0):
    k = mass_kg * (2 * np.pi * fn_hz) ** 2
    return _mdof([mass_kg], np.array([[k]]), np.array([[2 * zeta * np.sqrt(k * mass_kg)]]))


def _two_dof():
    """Driven mass 35 kg on the ground, a 10 kg member on it: modes at 2.0 and 4.6 Hz."""
    k1, k2 = 8.0e3, 6.0e3
    k = np.array([[k1 + k2, -k2], [-k2, k2]])
    return _mdof([35.0, 10.0], k, 1.5e-2 * k + 2.0 * np.eye(2))


def _respond(system, t: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Exact response to the linearly interpolated force (scipy's lsim)."""
    _, y, _ = signal.lsim(system, force, t)
    return y


def _quantize(v: np.ndarray, step: float) -> np.ndarray:
    return step * np.round(v / step)


def test_h1_h2_coherence_equal_direct_scipy_computation() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=20_000)
    y = signal.lfilter([0.2, 0.5, 0.1], [1.0, -0.6], x) + 0.3 * rng.normal(size=x.size)
    opts = {"fs": 200.0, "window": "hamming", "nperseg": 1000, "noverlap": 250}
    est1 = frf_with_coherence(x, y, estimator="H1", **opts)
    est2 = frf_with_coherence(x, y, estimator="H2", **opts)
    f, pxy = signal.csd(x, y, **opts)
    _, pxx = signal.welch(x, **opts)
    _, pyy = signal.welch(y, **opts)
    _, gamma2 = signal.coherence(x, y, **opts)
    np.testing.assert_allclose(est1.f_hz, f, rtol=0, atol=0)
    np.testing.assert_allclose(est1.h, pxy / pxx, rtol=1e-10)
    np.testing.assert_allclose(est2.h, pyy / np.conj(pxy), rtol=1e-10)
    np.testing.assert_allclose(est1.coherence, gamma2, rtol=1e-10)
    assert (est1.nperseg, est1.noverlap, est1.window, est1.n_segments) == (1000, 250, "hamming", 26)
    _, h_thin = frf(x, y, **opts)
    np.testing.assert_allclose(h_thin, est1.h, rtol=0)
    _, g_thin = coherence(x, y, **opts)
    np.testing.assert_allclose(g_thin, gamma2, rtol=1e-10)


def test_defaults_follow_the_paper_resolution_and_band() -> None:
    _, force = _chirp_force()
    est = frf_with_coherence(force, 1e-4 * force, FS, band_hz=(1.0, 7.0))
    assert (est.nperseg, est.noverlap, est.n_segments) == (20_000, 10_000, 9)
    assert est.f_hz[0] == pytest.approx(1.0, abs=1e-12)
    assert est.f_hz[-1] == pytest.approx(7.0, abs=1e-12)
    assert est.f_hz.size == 121
    np.testing.assert_allclose(np.diff(est.f_hz), 0.05, rtol=1e-9)
    np.testing.assert_allclose(est.h, 1e-4, rtol=1e-9)  # a pure gain comes out exactly
    np.testing.assert_allclose(est.coherence, 1.0, atol=1e-9)  # noise-free linear data


def test_pure_delay_gives_negative_phase_slope() -> None:
    """Pxy = E[conj(X) Y]: y(t) = x(t - d) must give H = exp(-2j pi f d), not its conjugate."""
    rng = np.random.default_rng(2)
    delay = 5
    w = rng.normal(size=50_000 + delay)
    x, y = w[delay:], w[:-delay]
    est = frf_with_coherence(x, y, 1000.0, nperseg=2000, band_hz=(0.0, 200.0))
    expected_phase = -2 * np.pi * est.f_hz * delay / 1000.0
    np.testing.assert_allclose(np.angle(est.h * np.exp(-1j * expected_phase)), 0.0, atol=0.02)
    # the segment misalignment of a delay d biases |H| by about 1 - d / nperseg (window-dependent)
    np.testing.assert_allclose(np.abs(est.h), 1.0, atol=0.02)


@pytest.mark.parametrize(("noise_on", "h1_expected", "h2_expected", "gamma2_expected"), [
    # y = 2 x; unit-variance white x; noise variance 1 on y (Pyy = 4 + 1) or 0.25 on x.
    ("output", 2.0, 2.0 * 5.0 / 4.0, 4.0 / 5.0),
    ("input", 2.0 / 1.25, 2.0, 1.0 / 1.25),
])
def test_noise_bias_of_h1_and_h2(noise_on: str, h1_expected: float, h2_expected: float,
                                 gamma2_expected: float) -> None:
    """H1 = H / (1 + Pmm/Pxx) under input noise m, H2 = H (1 + Pnn/Pyy) under output noise n."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=2**18)
    y = 2.0 * x
    if noise_on == "output":
        y = y + rng.normal(size=x.size)
    else:
        x = x + 0.5 * rng.normal(size=x.size)
    opts = {"fs": 1.0, "nperseg": 512}
    h1 = frf_with_coherence(x, y, estimator="H1", **opts)
    h2 = frf_with_coherence(x, y, estimator="H2", **opts)
    inner = slice(1, -1)  # the DC and Nyquist bins average half as many degrees of freedom
    assert np.mean(np.abs(h1.h[inner])) == pytest.approx(h1_expected, rel=0.01)
    assert np.mean(np.abs(h2.h[inner])) == pytest.approx(h2_expected, rel=0.01)
    assert np.mean(h1.coherence[inner]) == pytest.approx(gamma2_expected, abs=0.01)
    np.testing.assert_allclose(h1.coherence, h2.coherence, rtol=0)
    np.testing.assert_allclose(h1.h / h2.h, h1.coherence, rtol=1e-9)  # gamma2 = H1 / H2


@pytest.mark.parametrize("plant", ["sdof", "two_dof"])
def test_h1_matches_analytic_frf_on_a_quantized_chirp_test(plant: str) -> None:
    """The paper's protocol on a linear plant with the rig's sensor resolutions: within 1 dB."""
    system, analytic = _sdof(3.0, 0.05) if plant == "sdof" else _two_dof()
    t, force = _chirp_force(10.0)
    displacement = _respond(system, t, force)
    est = frf_with_coherence(_quantize(force, 5e-3), _quantize(displacement, 5e-5), FS,
                             band_hz=(1.0, 7.0))
    good = est.coherence > 0.9
    assert np.count_nonzero(good) >= 0.9 * est.f_hz.size  # the check covers most of the band
    error_db = 20 * np.log10(np.abs(est.h[good]) / np.abs(analytic(est.f_hz[good])))
    assert np.max(np.abs(error_db)) < 1.0
    phase_error = np.angle(est.h[good] / analytic(est.f_hz[good]))
    assert np.max(np.abs(phase_error)) < np.radians(10.0)


def test_chirp_welch_bias_at_a_sharp_resonance() -> None:
    """Documented bias: 20 s Hann segments flatten a zeta = 0.02 peak (half-power width
    0.12 Hz) by about 2 dB with the coherence above 0.9; one full-record boxcar segment does not."""
    system, analytic = _sdof(3.0, 0.02)
    t, force = _chirp_force(10.0)
    displacement = _respond(system, t, force)
    welch = frf_with_coherence(force, displacement, FS, band_hz=(1.0, 7.0))
    peak = np.argmin(np.abs(welch.f_hz - 3.0))
    peak_error_db = 20 * np.log10(np.abs(welch.h[peak] / analytic(welch.f_hz[[peak]])[0]))
    assert -3.0 < peak_error_db < -1.0
    assert welch.coherence.min() > 0.9
    whole = frf_with_coherence(force, displacement, FS, window="boxcar", nperseg=t.size,
                               band_hz=(1.0, 7.0))
    whole_error_db = 20 * np.log10(np.abs(whole.h / analytic(whole.f_hz)))
    assert np.max(np.abs(whole_error_db)) < 0.2


def test_chirp_input_power_ripples_with_the_segment_grid() -> None:
    """With half-overlapping Hann segments of 20 s a frequency swept at a segment centre gets
    window weight 1, one swept where two segments cross gets 0.5^2 + 0.5^2: Pxx varies 2:1."""
    _, force = _chirp_force(1.0)
    f, pxx = signal.welch(force, FS, nperseg=20_000)
    band = (f >= 1.0) & (f <= 7.0)
    assert np.max(pxx[band]) / np.min(pxx[band]) == pytest.approx(2.0, rel=0.02)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"x": np.ones(100), "y": np.ones(99)}, r"y: expected the length of x \(100\), got 99"),
    ({"x": np.ones((2, 50))}, r"x: expected a 1-D array, got shape \(2, 50\)"),
    ({"y": np.r_[np.ones(99), np.nan]}, r"y: expected finite samples, got 1 NaN/inf"),
    ({"fs": 0.0}, r"fs: expected a finite value > 0, got 0.0"),
    ({"fs": -10.0}, r"fs: expected a finite value > 0, got -10.0"),
    ({"fs": float("nan")}, r"fs: expected a finite value > 0, got nan"),
    ({"nperseg": 101}, r"nperseg: expected 2 <= nperseg <= len\(x\) = 100, got 101"),
    ({"nperseg": None, "resolution_hz": 0.05},
     r"nperseg: expected 2 <= nperseg <= len\(x\) = 100, got 20000"),
    ({"resolution_hz": 0.0, "nperseg": None}, r"resolution_hz: expected a finite value > 0"),
    ({"noverlap": 50}, r"noverlap: expected 0 <= noverlap < nperseg = 50, got 50"),
    ({"estimator": "H3"}, r"estimator: expected 'H1' or 'H2', got 'H3'"),
    ({"window": "nope"}, r"window: expected a scipy.signal.get_window name, got 'nope'"),
    ({"band_hz": (1.0, 600.0)}, r"band_hz: expected 0 <= low < high <= fs/2 = 500 Hz"),
    ({"band_hz": (-1.0, 7.0)}, r"band_hz: expected 0 <= low < high"),
    ({"band_hz": (7.0, 1.0)}, r"band_hz: expected 0 <= low < high"),
    ({"band_hz": (1.0, 1.01)}, r"band_hz: expected at least 2 frequency bins \(spacing 20 Hz\)"),
])
def test_bad_input_names_the_parameter(kwargs: dict, match: str) -> None:
    rng = np.random.default_rng(4)
    args = {"x": rng.normal(size=100), "y": rng.normal(size=100), "fs": 1000.0, "nperseg": 50}
    args.update(kwargs)
    with pytest.raises(FrfError, match=match):
        frf_with_coherence(**args)
