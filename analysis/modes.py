"""Modal quantities from measured FRFs: each resonance's natural frequency (Hz) and damping ratio.

    peaks = find_resonances(f_hz, h, band_hz=(1, 7))    # [Resonance]: peak and fit band, Hz
    fit = fit_mode(f_hz, h, fit_band_hz=(2.2, 3.1))     # ModeFit of the one mode in that band
    fits = fit_modes(f_hz, h, band_hz=(1, 7))           # [ModeFit], one per resonance
    rows = level_modes(level, estimates, scenario="safe", level_n=7.0, beta=2.1, band_hz=(1, 7))

`h` is a receptance X/F (m/N, complex, `analysis.frf`'s H1 or H2) at the ascending frequencies
`f_hz` (Hz). Near one resonance it is one mode plus the other modes' residuals (Ewins' form): a
constant R_K for the modes above the band and a mass line R_M / s^2 for those below. In the
variable s = j w / w_c, w = 2 pi f (rad/s), w_c = 2 pi f_c at the resonance's peak f_c:

    H(s) = (b0 + b1 s) / (a0 + a1 s + s^2) + R_K + R_M / s^2
         = (c0 + c1 s + c2 s^2 + c3 s^3 + c4 s^4) / (s^2 (a0 + a1 s + s^2))                  (1)

fitted as the right-hand side with five free real c_i (a rational fraction, Richardson and
Formenti's single-mode form with residuals; the one c more than the left-hand side's four
constants is a 1/s term, a residual of the other modes' damping). The roots of a0 + a1 s + s^2
are the mode's pole pair, s = (-zeta +- j sqrt(1 - zeta^2)) w_n / w_c, so

    f_n = f_c sqrt(a0)   (Hz, undamped natural frequency),   zeta = a1 / (2 sqrt(a0))   (1)   (2)

A single degree of freedom 1 / (k - m w^2 + j c w) is (1) exactly with c2 = 1 / (m w_c^2) the
only non-zero c_i, a0 = k / (m w_c^2) and a1 = c / (m w_c). The coefficients solve, over the fit
band's bins k (Sanathanan and Koerner's iteration, i = 1, 2, ...):

    minimize  sum_k | H_k s_k^2 D_i(s_k) - N_i(s_k) |^2 / |s_k^2 D_{i-1}(s_k)|^2,
    D_i(s) = a0 + a1 s + s^2,  N_i(s) = c0 + ... + c4 s^4

with D_0 = 1 (Levy's linearized fit): a real linear least squares in (a0, a1, c0..c4) each time
(real and imaginary parts stacked, H scaled to 1 at the peak), until a0 and a1 change by less
than 1e-12 (at most 50 times). At its fixed point the weighted residual is H_k - N(s_k) /
(s_k^2 D(s_k)), the error of the model itself, without Levy's bias towards the band's high end.
A fit is refused (`ModeFitError`) if the pole pair is not a stable underdamped mode (a0 <= 0,
a1 <= 0 or zeta >= 1) or f_n is outside the fit band.

Resonances (`find_resonances`): the local maxima of |H| (dB) with a prominence of at least
`prominence_db` (scipy.signal.find_peaks) whose peak lies in the analysis band; each one's fit
band reaches on both sides to the first bin below half the peak's |H| (-6 dB: +-sqrt(3) zeta f_n
for a light SDOF) but not past the lowest bin between it and the next resonance, with at least
`MIN_SIDE_BINS` bins on each side; given a coherence, a resonance whose fit band's median
coherence is below `min_coherence` is not fitted (at low force the noise makes peaks of its own;
the median, because Welch on a chirp dips the coherence at a sharp resonance without any noise).
At a scenario and level (`level_modes`), the resonances and their fit bands are found on the
level's mean Welch FRF (its coherence says which peaks are noise); the fits are made on the
whole-record FRFs (`analysis.frf.whole_record_frf`) when given, else on the Welch ones: the mean
over the repetitions (complex) is fitted for `frequency_hz` and `damping_ratio`, each repetition
in the same band, and the spread is the sample standard deviation (ddof = 1) of those per-run
values (NaN with fewer than 2 runs fitted). The whole record, because Welch's segments on a chirp
cut a light mode's ring-down and widen its peak: the damping of a light, low mode comes out high
(docs/frf-and-damage.md, "Modal quantities").
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from analysis.damage import LevelFrf
from analysis.frf import FrfEstimate

__all__ = ["METHOD", "MIN_COHERENCE", "PROMINENCE_DB", "WELCH", "WHOLE_RECORD", "LevelMode",
           "ModeFit", "ModeFitError", "Resonance", "find_resonances", "fit_mode", "fit_modes",
           "level_modes"]

METHOD = "rfp-sdof"
"""The name of the fit in the results: a single-mode rational fraction with residuals."""
WHOLE_RECORD, WELCH = "whole-record", "welch"
"""The FRF a `LevelMode` was fitted on (its `frf`)."""
PROMINENCE_DB = 3.0
"""Default prominence of a resonance's peak of |H|, dB."""
MIN_SIDE_BINS = 3
"""Fewest bins of a fit band on each side of its peak."""
MIN_COHERENCE = 0.85
"""Lowest median coherence over a fit band, where a coherence is given: measured, the demo's noise
peaks at 1 N have 0.51 and 0.83, resonances of linear plants under a fast chirp 0.86 and more."""
HALF_AMPLITUDE = 0.5
"""A fit band ends at the first bin below this fraction of the peak's |H| (-6 dB)."""
MAX_ITERATIONS = 50
TOLERANCE = 1e-12


class ModeFitError(ValueError):
    """No mode in the given band, or bad input; the message names the parameter or the band."""


@dataclass(frozen=True)
class Resonance:
    """A peak of |H| to fit: its frequency `peak_hz` and its fit band `fit_band_hz` (Hz)."""

    peak_hz: float
    fit_band_hz: tuple[float, float]


@dataclass(frozen=True)
class ModeFit:
    """One mode fitted by Eq. (1): natural frequency (Hz), damping ratio (1), the fit band (Hz),
    the frequency of its largest |H| (Hz), its bins, the relative RMS misfit
    sqrt(sum |H - model|^2 / sum |H|^2) (1), and the method."""

    frequency_hz: float
    damping_ratio: float
    fit_band_hz: tuple[float, float]
    peak_hz: float
    bins: int
    misfit: float
    method: str = METHOD


@dataclass(frozen=True)
class LevelMode:
    """One resonance of one scenario at one level: the row `modes` of `rig analyze --json`.

    level_n: force amplitude Q0 (N); beta: friction force / Q0 (1, None when unknown);
    frequency_hz (Hz) and damping_ratio (1): the fit of the level's mean FRF; frequency_sigma_hz
    (Hz) and damping_sigma (1): the sample std over the repetitions' fits (NaN below 2);
    repetitions: runs whose fit succeeded; fit_band_hz (Hz); peak_hz: the mean |H|'s peak in it
    (Hz); misfit: the mean's relative RMS misfit (1): large where friction makes the FRF no
    linear mode; frf: the FRF fitted, WHOLE_RECORD or WELCH; response: the response channel
    whose FRF it is (a velocity's or an acceleration's has the same poles as the displacement's).
    """

    scenario: str
    level_n: float
    beta: float | None
    frequency_hz: float
    damping_ratio: float
    frequency_sigma_hz: float
    damping_sigma: float
    method: str
    repetitions: int
    fit_band_hz: tuple[float, float]
    peak_hz: float
    misfit: float
    frf: str = WHOLE_RECORD
    response: str = "displacement"


def find_resonances(f_hz: ArrayLike, h: ArrayLike, band_hz: tuple[float, float], *,
                    prominence_db: float = PROMINENCE_DB, coherence: ArrayLike | None = None,
                    min_coherence: float = MIN_COHERENCE) -> list[Resonance]:
    """The resonances of |h| whose peak lies in `band_hz` (Hz), ascending (module docstring);
    with `coherence` (1, on f_hz), only those whose fit band's median coherence is >=
    min_coherence."""
    f, h = _frf(f_hz, h)
    gamma2 = None if coherence is None else np.asarray(coherence, dtype=float)
    if gamma2 is not None and gamma2.shape != f.shape:
        raise ModeFitError(f"coherence: expected the shape of f_hz {f.shape}, got {gamma2.shape}")
    if not prominence_db > 0:
        raise ModeFitError(f"prominence_db: expected > 0 dB, got {prominence_db!r}")
    magnitude = np.abs(h)
    peaks, _ = signal.find_peaks(20 * np.log10(np.maximum(magnitude, 1e-300)),
                                 prominence=prominence_db)
    valleys = [0, *(int(a + np.argmin(magnitude[a:b + 1])) for a, b in itertools.pairwise(peaks)),
               len(f) - 1]
    found = []
    for i, peak in enumerate(peaks):
        if not band_hz[0] <= f[peak] <= band_hz[1]:
            continue
        left, right = valleys[i], valleys[i + 1]
        low = magnitude < HALF_AMPLITUDE * magnitude[peak]
        lo = _first(low[left:peak][::-1], peak - left, peak, -1)
        hi = _first(low[peak + 1:right + 1], right - peak, peak, +1)
        lo = max(0, min(lo, peak - MIN_SIDE_BINS))
        hi = min(len(f) - 1, max(hi, peak + MIN_SIDE_BINS))
        if gamma2 is None or np.median(gamma2[lo:hi + 1]) >= min_coherence:
            found.append(Resonance(float(f[peak]), (float(f[lo]), float(f[hi]))))
    return found


def fit_mode(f_hz: ArrayLike, h: ArrayLike, fit_band_hz: tuple[float, float]) -> ModeFit:
    """The mode of Eq. (1) fitted to the bins of `h` (m/N) in `fit_band_hz` (Hz)."""
    f, h = _frf(f_hz, h)
    keep = (f >= fit_band_hz[0]) & (f <= fit_band_hz[1])
    if np.count_nonzero(keep) < 3:
        raise ModeFitError(f"fit_band_hz: expected at least 3 bins in {fit_band_hz} Hz, got "
                           f"{np.count_nonzero(keep)}")
    return _fit(f[keep], h[keep], (float(fit_band_hz[0]), float(fit_band_hz[1])))


def fit_modes(f_hz: ArrayLike, h: ArrayLike, band_hz: tuple[float, float], *,
              prominence_db: float = PROMINENCE_DB, coherence: ArrayLike | None = None,
              min_coherence: float = MIN_COHERENCE) -> list[ModeFit]:
    """Every resonance of `find_resonances` fitted by `fit_mode`; peaks with no mode skipped."""
    fits = []
    for resonance in find_resonances(f_hz, h, band_hz, prominence_db=prominence_db,
                                     coherence=coherence, min_coherence=min_coherence):
        try:
            fits.append(fit_mode(f_hz, h, resonance.fit_band_hz))
        except ModeFitError:
            continue  # a peak of noise, or a resonance the model cannot hold
    return fits


def level_modes(level: LevelFrf, estimates: Sequence[FrfEstimate], *, scenario: str,
                level_n: float, beta: float | None, band_hz: tuple[float, float],
                records: Sequence[FrfEstimate] = (), prominence_db: float = PROMINENCE_DB,
                min_coherence: float = MIN_COHERENCE,
                response: str = "displacement") -> list[LevelMode]:
    """The modes of one scenario at one level (N) in the analysis band `band_hz` (Hz): the
    resonances of `level.mean` where `level.coherence` >= min_coherence, fitted on the mean of the
    repetitions' whole-record FRFs `records` (all on one grid) and spread over each of them; on
    `level.mean` and the Welch `estimates` when `records` is empty or its grids differ."""
    fitted, kind = _fitted(estimates, records)
    rows: list[LevelMode] = []
    if not fitted:
        return rows
    for resonance in find_resonances(level.f_hz, level.mean, band_hz, prominence_db=prominence_db,
                                     coherence=level.coherence, min_coherence=min_coherence):
        try:
            mean = fit_mode(fitted[0].f_hz, np.mean([e.h for e in fitted], axis=0),
                            resonance.fit_band_hz)
        except ModeFitError:
            continue  # a peak of noise, or a resonance the model cannot hold
        runs = []
        for estimate in fitted:
            try:
                runs.append(fit_mode(estimate.f_hz, estimate.h, mean.fit_band_hz))
            except ModeFitError:
                continue  # this repetition has no mode there: left out of the spread
        frequency = np.array([r.frequency_hz for r in runs])
        damping = np.array([r.damping_ratio for r in runs])
        rows.append(LevelMode(
            scenario=scenario, level_n=float(level_n), beta=beta,
            frequency_hz=mean.frequency_hz, damping_ratio=mean.damping_ratio,
            frequency_sigma_hz=_std(frequency), damping_sigma=_std(damping), method=mean.method,
            repetitions=len(runs), fit_band_hz=mean.fit_band_hz, peak_hz=mean.peak_hz,
            misfit=mean.misfit, frf=kind, response=response))
    return rows


def _fitted(estimates: Sequence[FrfEstimate],
            records: Sequence[FrfEstimate]) -> tuple[Sequence[FrfEstimate], str]:
    """The FRFs to fit and their kind: `records` if they share one grid, else the Welch ones."""
    if records and all(r.f_hz.shape == records[0].f_hz.shape
                       and np.allclose(r.f_hz, records[0].f_hz) for r in records):
        return records, WHOLE_RECORD
    return estimates, WELCH


def _fit(f: NDArray[np.float64], h: NDArray[np.complex128],
         fit_band_hz: tuple[float, float]) -> ModeFit:
    """The Sanathanan-Koerner iteration of the module docstring on the bins (f, h)."""
    peak = int(np.argmax(np.abs(h)))
    f_c, scale = float(f[peak]), float(np.abs(h[peak]))
    if not (f_c > 0 and scale > 0):
        raise ModeFitError(f"fit_band_hz: expected a peak of |H| > 0 at f > 0 in {fit_band_hz} "
                           f"Hz, got |H| = {scale:g} at {f_c:g} Hz")
    s = 1j * f / f_c
    y = h / scale
    powers = s[:, None] ** np.arange(5)
    columns = np.concatenate([(s**2 * y)[:, None], (s**3 * y)[:, None], -powers], axis=1)
    weight = np.ones(f.shape)
    a0 = a1 = np.nan
    for _ in range(MAX_ITERATIONS):
        rows = columns * weight[:, None]
        target = -s**4 * y * weight
        x, *_ = np.linalg.lstsq(np.concatenate([rows.real, rows.imag]),
                                np.concatenate([target.real, target.imag]), rcond=None)
        converged = abs(x[0] - a0) <= TOLERANCE * abs(x[0]) and \
            abs(x[1] - a1) <= TOLERANCE * abs(x[0])
        a0, a1 = float(x[0]), float(x[1])
        weight = 1.0 / np.maximum(np.abs(s**2 * (a0 + a1 * s + s**2)), 1e-300)
        if converged:
            break
    if not (a0 > 0 and a1 > 0 and a1 < 2 * np.sqrt(a0)):
        raise ModeFitError(f"fit_band_hz: expected one underdamped mode in {fit_band_hz} Hz, "
                           f"got the denominator s^2 + {a1:.4g} s + {a0:.4g}")
    frequency, damping = f_c * float(np.sqrt(a0)), a1 / (2 * float(np.sqrt(a0)))
    if not fit_band_hz[0] <= frequency <= fit_band_hz[1]:
        raise ModeFitError(f"fit_band_hz: expected the mode within {fit_band_hz} Hz, got "
                           f"{frequency:.4g} Hz")
    model = (powers @ x[2:]) / (s**2 * (a0 + a1 * s + s**2))
    misfit = float(np.sqrt(np.sum(np.abs(y - model) ** 2) / np.sum(np.abs(y) ** 2)))
    return ModeFit(frequency, damping, fit_band_hz, f_c, len(f), misfit)


def _first(below: NDArray[np.bool_], default: int, peak: int, step: int) -> int:
    """The index of the first bin below the threshold walking from `peak` by `step` (+-1)
    (inclusive), or `peak + step * default` when none is."""
    hits = np.flatnonzero(below)
    return peak + step * (int(hits[0]) + 1 if hits.size else default)


def _std(values: NDArray[np.float64]) -> float:
    return float(np.std(values, ddof=1)) if values.size >= 2 else float("nan")


def _frf(f_hz: ArrayLike, h: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    f = np.asarray(f_hz, dtype=float)
    values = np.asarray(h, dtype=complex)
    if f.ndim != 1 or values.shape != f.shape:
        raise ModeFitError(f"h: expected the shape of f_hz {f.shape}, got {values.shape}")
    if f.size < 3 or not np.all(np.diff(f) > 0):
        raise ModeFitError("f_hz: expected at least 3 ascending frequencies, got "
                           f"{f.size} {'ascending' if np.all(np.diff(f) > 0) else 'unsorted'}")
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(values))):
        raise ModeFitError("h: expected finite values, got NaN/inf")
    return f, values
