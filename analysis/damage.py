"""Damage detection on measured FRFs: repetitions -> level FRF, the z-test of Eq. (28), confusion.

The paper's Eq. (28) (Section 5.2), over the analysis band [f_i, f_f] (Hz, default 1-7 Hz):

    eps = 1 / (f_f - f_i) * integral_{f_i}^{f_f} |X_S(f) - X_D(f)| / (sigma_S sqrt 2) df  <=  z

What the symbols are here (options in brackets, defaults first):

- X_S, X_D: the complex mean over the repetitions of one run's Welch FRF (m/N) of the reference
  (safe) and the damaged scenario at the same force level.
- |X_S - X_D| [`difference`]: "magnitude" ||X_S| - |X_D|| in m/N; "db" |20 log10 |X_S| -
  20 log10 |X_D|| in dB re 1 m/N; "complex" |X_S - X_D| in m/N. Same readings as Eq. (27) in
  `analysis.error`, whose integrand and band mean are reused.
- sigma_S [`spread` of the safe `LevelFrf`, `sigma`]: the sample standard deviation (ddof = 1) over
  the safe repetitions of the same quantity: of |H_r| (m/N), of 20 log10 |H_r| (dB), or the complex
  sqrt(sum |H_r - X_S|^2 / (n - 1)) (m/N). "per_frequency": sigma_S(f) inside the integral;
  "band": one number, the RMS of sigma_S(f) over the band. It is the scatter of one repetition, not
  the standard error of the mean: see `docs/frf-and-damage.md` for what that does to the
  false-alarm rate.
- z: the two-sided standard normal quantile at the confidence (`z_threshold`); damage is detected
  when eps > z.

The difference is taken between the level means (|mean|, not mean of |H_r|), the spread between the
repetitions; the two differ by O(sigma^2 / |X|), which matters only where the coherence is poor.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from analysis.defaults import DEFAULT_BAND_HZ, DEFAULT_CONFIDENCE
from analysis.error import _difference, _mean_over
from analysis.frf import FrfEstimate

__all__ = [
    "DamageError",
    "Detection",
    "LevelFrf",
    "combine_repetitions",
    "confusion",
    "detect",
    "error_function",
    "false_alarm_split",
    "z_threshold",
]


SpreadKind = Literal["magnitude", "db", "complex"]
SigmaMode = Literal["per_frequency", "band"]
SPREAD_KINDS: tuple[str, ...] = ("magnitude", "db", "complex")


class Verdict(Protocol):
    """What the confusion table counts: a scenario and whether damage was detected."""

    @property
    def scenario(self) -> str: ...

    @property
    def detected(self) -> bool: ...


class DamageError(ValueError):
    """Bad input to the damage analysis; the message names the parameter, expected vs actual."""


@dataclass(frozen=True)
class LevelFrf:
    """FRF of one scenario at one force level over its repetitions.

    f_hz (Hz); mean: complex mean of the used runs' FRFs (m/N); spread: per-frequency sample std
    (ddof = 1) over the used runs of |H| (m/N), 20 log10 |H| (dB) or complex H (m/N), as named by
    spread_kind; coherence: mean over the used runs (1); run_ids: the runs used; left_out:
    (run_id, reason) of the runs not used.
    """

    f_hz: NDArray[np.float64]
    mean: NDArray[np.complex128]
    spread: NDArray[np.float64]
    spread_kind: SpreadKind
    coherence: NDArray[np.float64]
    run_ids: tuple[str, ...]
    left_out: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        _require(self.spread_kind in SPREAD_KINDS, "spread_kind", f"one of {list(SPREAD_KINDS)}",
                 self.spread_kind)
        shape = np.shape(self.f_hz)
        for name in ("mean", "spread", "coherence"):
            _require(np.shape(getattr(self, name)) == shape, name,
                     f"the shape of f_hz {shape}", np.shape(getattr(self, name)))

    @property
    def n_used(self) -> int:
        """Number of repetitions behind `mean` and `spread`."""
        return len(self.run_ids)


@dataclass(frozen=True)
class Detection:
    """The z-test of one scenario against the reference at one force level.

    level_n: force amplitude Q0 (N); beta: friction force / Q0 (1), None when unknown; error: eps
    of Eq. (28) (1); threshold: z (1); detected: error > threshold; repetitions and
    reference_repetitions: runs used on each side; error_eq27: the band mean of |X_S - X_D|
    of Eq. (27), in the units of the difference (the response's FRF unit, e.g. m/N, or dB);
    response: the response channel whose FRFs were compared.
    """

    scenario: str
    level_n: float
    beta: float | None
    error: float
    threshold: float
    detected: bool
    repetitions: int
    reference_repetitions: int
    error_eq27: float
    response: str = "displacement"


def combine_repetitions(estimates: Mapping[str, FrfEstimate], *, spread: SpreadKind = "magnitude",
                        min_coherence: float | None = None,
                        left_out: Iterable[tuple[str, str]] = ()) -> LevelFrf:
    """Mean FRF and spread of one scenario and level over its repetitions.

    estimates: run_id -> that run's FRF, all on the same frequency grid. left_out: runs already
    rejected upstream (incomplete, aborted, control error) as (run_id, reason), carried through.
    min_coherence: also leave out runs whose coherence, averaged over their bins, is below it.
    At least 2 runs must remain (a spread needs 2).
    """
    _require(spread in SPREAD_KINDS, "spread", f"one of {list(SPREAD_KINDS)}", spread)
    rejected = list(left_out)
    both = sorted({run_id for run_id, _ in rejected} & set(estimates))
    _require(not both, "left_out", "runs that have no estimate", both)
    used = {}
    for run_id, est in estimates.items():
        if min_coherence is not None and float(np.mean(est.coherence)) < min_coherence:
            rejected.append((run_id, f"low coherence: mean {np.mean(est.coherence):.3f} "
                                     f"< {min_coherence:g}"))
        else:
            used[run_id] = est
    if len(used) < 2:
        raise DamageError(f"estimates: expected at least 2 usable repetitions for a spread, got "
                          f"{len(used)} (left out: {rejected})")
    first_id, first = next(iter(used.items()))
    for run_id, est in used.items():
        _require(est.f_hz.shape == first.f_hz.shape and np.allclose(est.f_hz, first.f_hz),
                 f"estimates[{run_id!r}].f_hz",
                 f"the grid of {first_id!r} ({_grid_text(first.f_hz)})", _grid_text(est.f_hz))
        _require(est.estimator == first.estimator, f"estimates[{run_id!r}].estimator",
                 f"{first.estimator!r} like {first_id!r}", est.estimator)
    h = np.stack([est.h for est in used.values()])
    return LevelFrf(f_hz=first.f_hz, mean=h.mean(axis=0), spread=_spread(h, spread),
                    spread_kind=spread,
                    coherence=np.mean([est.coherence for est in used.values()], axis=0),
                    run_ids=tuple(used), left_out=tuple(rejected))


def error_function(safe: LevelFrf, damaged: LevelFrf,
                   band_hz: tuple[float, float] = DEFAULT_BAND_HZ, *,
                   difference: SpreadKind | None = None,
                   sigma: SigmaMode = "per_frequency") -> float:
    """eps of Eq. (28) (dimensionless): band mean of |X_S - X_D| / (sigma_S sqrt 2).

    difference: the reading of |X_S - X_D|, default and required equal to safe.spread_kind so that
    numerator and sigma_S share units. sigma: "per_frequency" or "band" (module docstring).
    """
    return _eps(safe, *_gap(safe, damaged, band_hz, difference), sigma)


def z_threshold(confidence: float = DEFAULT_CONFIDENCE) -> float:
    """Two-sided standard normal quantile: P(|Z| <= z) = confidence; 0.997 -> 2.968, the default
    (`analysis.defaults.DEFAULT_CONFIDENCE`, 99.73 %) -> 3.

    Two-sided because eps averages |X_S - X_D|: a damage may raise or lower the FRF.
    """
    _require(0.0 < confidence < 1.0, "confidence", "a value in (0, 1)", confidence)
    return float(stats.norm.ppf(0.5 + confidence / 2.0))


def detect(safe: LevelFrf, damaged: LevelFrf, *, scenario: str, level_n: float,
           friction_force_n: float | None = None,
           band_hz: tuple[float, float] = DEFAULT_BAND_HZ, difference: SpreadKind | None = None,
           sigma: SigmaMode = "per_frequency",
           confidence: float = DEFAULT_CONFIDENCE, response: str = "displacement") -> Detection:
    """The z-test of `damaged` against the reference `safe` at force level `level_n` (N).

    friction_force_n: the joint friction force (N), for beta = friction_force_n / level_n;
    response: the name of the channel whose FRFs these are (kept in the `Detection`).
    """
    _require(np.isfinite(level_n) and level_n > 0, "level_n", "a force amplitude > 0 N", level_n)
    beta = None
    if friction_force_n is not None:
        _require(np.isfinite(friction_force_n) and friction_force_n >= 0, "friction_force_n",
                 "a force >= 0 N", friction_force_n)
        beta = friction_force_n / level_n
    gap, lo, hi = _gap(safe, damaged, band_hz, difference)
    eps = _eps(safe, gap, lo, hi, sigma)
    z = z_threshold(confidence)
    return Detection(scenario=scenario, level_n=float(level_n), beta=beta, error=eps,
                     threshold=z, detected=bool(eps > z), repetitions=damaged.n_used,
                     reference_repetitions=safe.n_used,
                     error_eq27=_mean_over(safe.f_hz, gap, lo, hi), response=response)


def false_alarm_split(safe_estimates: Mapping[str, FrfEstimate], *, level_n: float,
                      scenario: str = "safe",
                      split: Literal["interleaved", "halves"] = "interleaved",
                      spread: SpreadKind = "magnitude", min_coherence: float | None = None,
                      friction_force_n: float | None = None,
                      band_hz: tuple[float, float] = DEFAULT_BAND_HZ,
                      sigma: SigmaMode = "per_frequency",
                      confidence: float = DEFAULT_CONFIDENCE,
                      response: str = "displacement") -> Detection:
    """The z-test of one half of the reference runs against the other: detected = false alarm.

    split: "interleaved" (runs 1, 3, 5, ... against 2, 4, 6, ...) or "halves" (the first
    ceil(n / 2) runs against the rest, which also exposes a drift of the rig during the campaign).
    The first group is the reference (the order of `safe_estimates`: pass them shuffled for a
    random split). Needs at least 4 repetitions.
    """
    ids = list(safe_estimates)
    _require(len(ids) >= 4, "safe_estimates", "at least 4 repetitions (2 per half)", len(ids))
    if split == "interleaved":
        groups = (ids[0::2], ids[1::2])
    else:
        _require(split == "halves", "split", "'interleaved' or 'halves'", split)
        groups = (ids[:(len(ids) + 1) // 2], ids[(len(ids) + 1) // 2:])
    reference, other = (combine_repetitions({i: safe_estimates[i] for i in g}, spread=spread,
                                            min_coherence=min_coherence) for g in groups)
    return detect(reference, other, scenario=scenario, level_n=level_n,
                  friction_force_n=friction_force_n, band_hz=band_hz, sigma=sigma,
                  confidence=confidence, response=response)


def confusion(detections: Iterable[Verdict], truth: Mapping[str, bool]) -> dict[str, object]:
    """Counts and rates of the decisions against the truth (scenario -> actually damaged): each a
    `Detection` or an `analysis.decision.Decision` (its scenario and whether it detected).

    A `false_alarm_split` detection carries the reference scenario, whose truth is False.
    Rates are None where their denominator is 0.
    """
    counts = {"detected": 0, "missed": 0, "false_alarms": 0, "correct_rejections": 0}
    for d in detections:
        _require(d.scenario in truth, "truth", f"an entry for scenario {d.scenario!r}",
                 sorted(truth))
        key = {(True, True): "detected", (True, False): "missed", (False, True): "false_alarms",
               (False, False): "correct_rejections"}[(bool(truth[d.scenario]), d.detected)]
        counts[key] += 1
    damaged = counts["detected"] + counts["missed"]
    intact = counts["false_alarms"] + counts["correct_rejections"]
    return {**counts,
            "detection_rate": counts["detected"] / damaged if damaged else None,
            "false_alarm_rate": counts["false_alarms"] / intact if intact else None}


def _spread(h: NDArray[np.complex128], kind: str) -> NDArray[np.float64]:
    """Sample std (ddof = 1) over axis 0 of |h| (m/N), 20 log10 |h| (dB) or complex h (m/N)."""
    if kind == "complex":
        return np.sqrt(np.sum(np.abs(h - h.mean(axis=0)) ** 2, axis=0) / (h.shape[0] - 1))
    magnitude = np.abs(h)
    if kind == "db":
        _require(bool(np.all(magnitude > 0)), "estimates", "nonzero |H| for spread='db'",
                 "|H| = 0")
        return np.std(20.0 * np.log10(magnitude), axis=0, ddof=1)
    return np.std(magnitude, axis=0, ddof=1)


def _eps(safe: LevelFrf, gap: NDArray[np.float64], lo: float, hi: float,
         sigma: SigmaMode) -> float:
    """Band mean over [lo, hi] Hz of gap / (sigma_S sqrt 2), sigma_S per frequency or one RMS."""
    in_band = (safe.f_hz >= lo) & (safe.f_hz <= hi)
    if sigma == "per_frequency":
        zero = in_band & ~(safe.spread > 0)
        _require(not np.any(zero), "safe.spread", "> 0 at every frequency of the band",
                 f"0 at {safe.f_hz[zero][:5].tolist()} Hz")
        return _mean_over(safe.f_hz, gap / (safe.spread * np.sqrt(2.0)), lo, hi)
    _require(sigma == "band", "sigma", "'per_frequency' or 'band'", sigma)
    sigma_band = np.sqrt(_mean_over(safe.f_hz, safe.spread**2, lo, hi))
    _require(sigma_band > 0, "safe.spread", "> 0 somewhere in the band", 0.0)
    return _mean_over(safe.f_hz, gap, lo, hi) / (sigma_band * np.sqrt(2.0))


def _gap(safe: LevelFrf, damaged: LevelFrf, band_hz: tuple[float, float],
         difference: SpreadKind | None) -> tuple[NDArray[np.float64], float, float]:
    """|X_S - X_D| on the common grid in the safe spread's reading, and the checked band."""
    difference = safe.spread_kind if difference is None else difference
    _require(difference == safe.spread_kind, "difference",
             f"the reading of safe.spread ({safe.spread_kind!r}) so that units match", difference)
    _require(damaged.f_hz.shape == safe.f_hz.shape and np.allclose(damaged.f_hz, safe.f_hz),
             "damaged.f_hz", f"the safe grid ({_grid_text(safe.f_hz)})", _grid_text(damaged.f_hz))
    lo, hi = (float(b) for b in band_hz)
    _require(safe.f_hz[0] <= lo < hi <= safe.f_hz[-1], "band_hz",
             f"f_i < f_f within the data [{safe.f_hz[0]:g}, {safe.f_hz[-1]:g}] Hz", band_hz)
    return _difference(safe.mean, damaged.mean, difference), lo, hi


def _grid_text(f_hz: NDArray[np.float64]) -> str:
    return f"{f_hz.size} bins, {f_hz[0]:g}-{f_hz[-1]:g} Hz" if f_hz.size else "0 bins"


def _require(ok: bool, name: str, expected: str, actual: object) -> None:
    if not ok:
        raise DamageError(f"{name}: expected {expected}, got {actual!r}")
