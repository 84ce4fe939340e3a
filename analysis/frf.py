"""Welch estimates of the transmissibility X(f) = displacement / force (m/N) and of the coherence.

Input x is the measured force (N), output y the measured displacement (m), both sampled at `fs`
(Hz).
Spectra are Welch averages (`scipy.signal.csd`, one-sided density, `detrend="constant"` per segment,
no padding) with Pxy = E[conj(X) Y], so that a pure delay d gives H = exp(-2j pi f d):

- H1 = Pxy / Pxx: unbiased under noise on the output, biased low by 1 / (1 + Pnn/Pxx) under noise
  on the input (default; the force sensor is the cleaner channel on the rig).
- H2 = Pyy / Pyx = Pyy / conj(Pxy): unbiased under input noise, biased high under output noise.
- gamma2 = |Pxy|^2 / (Pxx Pyy) = H1 / H2, in [0, 1].

Default segment: 1 / `resolution_hz` seconds (20 s at the paper's 0.05 Hz), Hann window, half
overlap (scipy's default). On the rig's linear chirp the segments are not stationary: see
`docs/frf-and-damage.md` for what that does to the input power per frequency and to sharp
resonances.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from analysis.defaults import DEFAULT_ESTIMATOR, DEFAULT_RESOLUTION_HZ, DEFAULT_WINDOW

__all__ = [
    "FrfError",
    "FrfEstimate",
    "coherence",
    "frf",
    "frf_with_coherence",
    "whole_record_frf",
]


Estimator = Literal["H1", "H2"]


class FrfError(ValueError):
    """Bad input to an FRF estimate; the message names the parameter, expected vs actual."""


@dataclass(frozen=True)
class FrfEstimate:
    """One run's FRF `h` (m/N, complex) and `coherence` (1) at `f_hz` (Hz), and how it was made."""

    f_hz: NDArray[np.float64]
    h: NDArray[np.complex128]
    coherence: NDArray[np.float64]
    estimator: Estimator
    nperseg: int
    noverlap: int
    window: str
    n_segments: int
    fs_hz: float


def frf(x: ArrayLike, y: ArrayLike, fs: float, *, window: str = DEFAULT_WINDOW,
        nperseg: int | None = None, noverlap: int | None = None,
        estimator: Estimator = DEFAULT_ESTIMATOR, band_hz: tuple[float, float] | None = None,
        resolution_hz: float = DEFAULT_RESOLUTION_HZ,
        ) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    """Frequencies (Hz) and FRF y/x (m/N for displacement over force); see `frf_with_coherence`."""
    est = frf_with_coherence(x, y, fs, window=window, nperseg=nperseg, noverlap=noverlap,
                             estimator=estimator, band_hz=band_hz, resolution_hz=resolution_hz)
    return est.f_hz, est.h


def coherence(x: ArrayLike, y: ArrayLike, fs: float, *, window: str = DEFAULT_WINDOW,
              nperseg: int | None = None, noverlap: int | None = None,
              band_hz: tuple[float, float] | None = None,
              resolution_hz: float = DEFAULT_RESOLUTION_HZ,
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Frequencies (Hz) and ordinary coherence gamma2 (1) of x and y; see `frf_with_coherence`."""
    est = frf_with_coherence(x, y, fs, window=window, nperseg=nperseg, noverlap=noverlap,
                             band_hz=band_hz, resolution_hz=resolution_hz)
    return est.f_hz, est.coherence


def frf_with_coherence(x: ArrayLike, y: ArrayLike, fs: float, *, window: str = DEFAULT_WINDOW,
                       nperseg: int | None = None, noverlap: int | None = None,
                       estimator: Estimator = DEFAULT_ESTIMATOR,
                       band_hz: tuple[float, float] | None = None,
                       resolution_hz: float = DEFAULT_RESOLUTION_HZ) -> FrfEstimate:
    """Welch FRF y/x and coherence of one run.

    x: input (force, N), y: output (displacement, m), equal-length 1-D finite arrays; fs: sample
    rate (Hz). nperseg: samples per segment, default round(fs / resolution_hz); noverlap: default
    nperseg // 2. band_hz: keep only bins with band_hz[0] <= f <= band_hz[1] (Hz), which must lie
    in [0, fs / 2]; pass the excited band, outside it the ratio is noise over noise.
    """
    x_arr, y_arr = _signals(x, y)
    fs = _positive("fs", fs)
    nperseg, noverlap = _segments(len(x_arr), fs, nperseg, noverlap, resolution_hz)
    if estimator not in ("H1", "H2"):
        raise FrfError(f"estimator: expected 'H1' or 'H2', got {estimator!r}")
    f_hz, pxx, pyy, pxy = _welch_spectra(x_arr, y_arr, fs, window, nperseg, noverlap)
    keep = _band_mask(f_hz, band_hz, fs)
    f_hz, pxx, pyy, pxy = f_hz[keep], pxx[keep], pyy[keep], pxy[keep]
    h = pxy / pxx if estimator == "H1" else pyy / np.conj(pxy)
    gamma2 = np.abs(pxy) ** 2 / (pxx * pyy)
    return FrfEstimate(f_hz=f_hz, h=h, coherence=gamma2, estimator=estimator, nperseg=nperseg,
                       noverlap=noverlap, window=window,
                       n_segments=1 + (len(x_arr) - nperseg) // (nperseg - noverlap), fs_hz=fs)


def whole_record_frf(x: ArrayLike, y: ArrayLike, fs: float, *,
                     estimator: Estimator = DEFAULT_ESTIMATOR,
                     band_hz: tuple[float, float] | None = None) -> FrfEstimate:
    """The FRF y/x of one run from one boxcar segment of its whole record: the ratio of the two
    Fourier transforms (m/N), at the record's resolution fs / len(x) (Hz).

    Unbiased on a chirp whose response has died out within the record, where Welch's segments cut
    a light mode's ring-down and widen its peak (docs/frf-and-damage.md, "Modal quantities"); no
    averaging, so its coherence is 1 by construction (average over repetitions instead).
    """
    return frf_with_coherence(x, y, fs, window="boxcar", nperseg=len(np.asarray(x)), noverlap=0,
                              estimator=estimator, band_hz=band_hz)


def _welch_spectra(x: NDArray[np.float64], y: NDArray[np.float64], fs: float, window: str,
                   nperseg: int, noverlap: int) -> tuple[NDArray[np.float64], ...]:
    """f (Hz), Pxx (N^2/Hz), Pyy (m^2/Hz), Pxy (N m/Hz): one Welch pass over pairs xx, xy, yy."""
    try:
        f_hz, p = signal.csd(np.stack([x, x, y]), np.stack([x, y, y]), fs=fs, window=window,
                             nperseg=nperseg, noverlap=noverlap, detrend="constant")
    except ValueError as exc:  # scipy rejects unknown window names
        raise FrfError(f"window: expected a scipy.signal.get_window name, got {window!r} "
                       f"({exc})") from exc
    return f_hz, p[0].real, p[2].real, p[1]


def _signals(x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    arrays = []
    for name, v in (("x", x), ("y", y)):
        a = np.asarray(v, dtype=float)
        if a.ndim != 1:
            raise FrfError(f"{name}: expected a 1-D array, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = np.count_nonzero(~np.isfinite(a))
            raise FrfError(f"{name}: expected finite samples, got {bad} NaN/inf")
        arrays.append(a)
    if len(arrays[0]) != len(arrays[1]):
        raise FrfError(f"y: expected the length of x ({len(arrays[0])}), got {len(arrays[1])}")
    return arrays[0], arrays[1]


def _positive(name: str, value: float) -> float:
    if not (np.isfinite(value) and value > 0):
        raise FrfError(f"{name}: expected a finite value > 0, got {value!r}")
    return float(value)


def _segments(n: int, fs: float, nperseg: int | None, noverlap: int | None,
              resolution_hz: float) -> tuple[int, int]:
    if nperseg is None:
        nperseg = round(fs / _positive("resolution_hz", resolution_hz))
    if not 2 <= nperseg <= n:
        raise FrfError(f"nperseg: expected 2 <= nperseg <= len(x) = {n}, got {nperseg}")
    if noverlap is None:
        noverlap = nperseg // 2
    if not 0 <= noverlap < nperseg:
        raise FrfError(f"noverlap: expected 0 <= noverlap < nperseg = {nperseg}, got {noverlap}")
    return int(nperseg), int(noverlap)


def _band_mask(f_hz: NDArray[np.float64], band_hz: tuple[float, float] | None,
               fs: float) -> NDArray[np.bool_]:
    if band_hz is None:
        return np.ones(f_hz.shape, dtype=bool)
    lo, hi = band_hz
    if not (0 <= lo < hi <= fs / 2):
        raise FrfError(f"band_hz: expected 0 <= low < high <= fs/2 = {fs / 2:g} Hz, got {band_hz}")
    tol = 1e-6 * (f_hz[1] - f_hz[0])  # band edges given in Hz land on bins up to rounding
    keep = (f_hz >= lo - tol) & (f_hz <= hi + tol)
    if np.count_nonzero(keep) < 2:
        raise FrfError(f"band_hz: expected at least 2 frequency bins (spacing "
                       f"{f_hz[1] - f_hz[0]:g} Hz), got {np.count_nonzero(keep)} in {band_hz}")
    return keep
