"""Force-amplitude control: the controller, the learned drive profile, the run's control quality.

The drive is `u(t) = U(t) sin(phi(t))` with the chirp phase `phi` (see `rig.stimulus.excitation`);
this
module sets the amplitude `U` (V) so that the force amplitude at the chirp frequency, measured by
the tracking filter, stays at the target (the level Q0 times the chirp's fade, N). Units are SI.

The control law (`ForceController`), with `P(f)` the drive profile in V per N of target (the learned
feedforward, or the constant `initial_drive_v_per_n`) and `c` a dimensionless correction:

    U = target * P(f) * c,        c_goal = mean_w(target * c) / A_w

`A_w` is the force amplitude and `mean_w(target * c)` the mean of the normalized command `U / P`
(N), both over the same tracking window (the last whole chirp period of phase). Their ratio is the
gain of the plant relative to the profile, measured without lag between cause and effect, so
`c = c_goal` would hold the target after one window whatever the plant's gain. `c` follows `c_goal`
in the log domain, first-order with a time constant of `correction_time_windows` windows or, with a
feedforward profile, `correction_time_windows_learned` windows, plus `correction_time_s` (all 0 by
default: at once), and never faster than `max_correction_db_per_s`. Without a profile the
controller is an estimate-and-invert loop whose error comes from the plant's gain changing within
one window (a resonance's force drop-out swept fast); with one, the profile carries the gain's
shape over frequency without lag and `c` what differs from the run it was learned in. A slower
correction chases less of the cycle-to-cycle scatter of stick-slip but follows less of the
run-to-run changes of friction (see `docs/control.md` for the measured trade-off).

Learning (`DriveProfile.learn`) is iterative learning control over repetitions of the same chirp:
the drive a run applied, corrected by the error it achieved, becomes the next run's `P(f)`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from math import exp as _exp
from math import log as _log
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, ValidationError, model_validator

from rig.files import write_whole
from sim.schema.configfile import KeyProblems, StrictModel

__all__ = [
    "ControlConfig",
    "ControlError",
    "ControlQuality",
    "DriveProfile",
    "ForceController",
    "LearningConfig",
    "ProfileBins",
    "ProfileError",
    "control_quality",
]

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
_NEPER_PER_DB = math.log(10.0) / 20.0


class ControlError(ValueError):
    """A control parameter or recorded array is unusable; the message names it."""


class ProfileError(ValueError):
    """A drive-profile file cannot be read; the message names the file and the key."""


class LearningConfig(StrictModel):
    """How a drive profile is learned from a run (see `DriveProfile.learn`)."""

    enabled: bool = True
    resolution_hz: Annotated[float, Field(gt=0, le=0.5, allow_inf_nan=False)] = 0.01
    smoothing_hz: NonNegative = 0.03      # width of the zero-phase moving average over frequency
    gain: Annotated[float, Field(ge=0, le=1.5, allow_inf_nan=False)] = 1.0  # ILC gain on the error
    memory: Annotated[int, Field(ge=1)] = 1  # runs averaged into the profile (1: the newest only)
    max_step_db: Positive = 6.0           # largest change per run from the drive applied, dB


class ControlConfig(StrictModel):
    """The force-amplitude loop: tracking filter, controller and learning."""

    tracking_periods: Annotated[int, Field(ge=1, le=16)] = 1   # filter window, whole chirp periods
    tracking_max_window_s: Annotated[float, Field(gt=0, le=60, allow_inf_nan=False)] = 4.0
    initial_drive_v_per_n: Positive = 0.1     # drive per N of target without a profile, V/N
    correction_time_windows: NonNegative = 0.0  # time constant of the correction, in windows
    correction_time_windows_learned: NonNegative = 0.0  # the same with a feedforward profile
    correction_time_s: NonNegative = 0.0        # added to either, s
    max_correction_db_per_s: Positive = 40.0
    drive_limit_v: Positive = 10.0            # the controller never asks for more amplitude, V
    quality_band_hz: tuple[NonNegative, NonNegative] = (1.0, 10.0)  # where quality is measured
    learning: LearningConfig = LearningConfig()

    @model_validator(mode="after")
    def _band_ordered(self) -> ControlConfig:
        lo, hi = self.quality_band_hz
        if not lo < hi:
            raise KeyProblems([(("quality_band_hz",), "expected [low, high] with low < high (Hz)",
                                list(self.quality_band_hz))])
        return self


class ForceController:
    """The control law of the module docstring; `update` is called once per cycle (no allocation).

    After `update`, `normalized_n` is the command's `U / P` (N): the tracking filter averages it as
    the reference for the next `update`.
    """

    __slots__ = ("_constant_v_per_n", "_limit_v", "_lookup", "_max_step", "_tau_s", "_tau_windows",
                 "config", "cycle_s", "drive_amplitude_v", "feedforward", "log_correction",
                 "normalized_n")

    def __init__(self, config: ControlConfig, cycle_s: float,
                 feedforward: DriveProfile | None = None) -> None:
        if not (cycle_s > 0 and math.isfinite(cycle_s)):
            raise ControlError(f"cycle_s: expected a finite value > 0 s, got {cycle_s!r}")
        self.config = config
        self.cycle_s = cycle_s
        self.feedforward = feedforward
        self._lookup = None if feedforward is None else feedforward.v_per_n
        self._constant_v_per_n = config.initial_drive_v_per_n
        self._limit_v = config.drive_limit_v
        self._max_step = config.max_correction_db_per_s * _NEPER_PER_DB * cycle_s
        self._tau_windows = (config.correction_time_windows if feedforward is None
                             else config.correction_time_windows_learned)
        self._tau_s = config.correction_time_s
        self.reset()

    def reset(self) -> None:
        """Back to the start of a run: correction 1."""
        self.log_correction = 0.0
        self.normalized_n = 0.0
        self.drive_amplitude_v = 0.0

    def profile_v_per_n(self, freq_hz: float) -> float:
        """P(f): the feedforward's drive per N of target at `freq_hz`, or the initial constant."""
        lookup = self._lookup
        return self._constant_v_per_n if lookup is None else lookup(freq_hz)

    def update(self, freq_hz: float, target_n: float, valid: bool, amplitude_n: float,
               reference_n: float, window_s: float) -> float:
        """Next drive amplitude (V) from the tracking filter's last window.

        `amplitude_n`: force amplitude over the window; `reference_n`: mean of `normalized_n` over
        the same window; `valid`: the window spans its whole periods; `window_s`: its length.
        """
        log_c = self.log_correction
        if valid and amplitude_n > 0.0 and reference_n > 0.0:
            error = _log(reference_n / amplitude_n) - log_c
            tau = self._tau_windows * window_s + self._tau_s
            if tau > 0.0:
                error *= self.cycle_s / (tau + self.cycle_s)
            limit = self._max_step
            if error > limit:
                error = limit
            elif error < -limit:
                error = -limit
            log_c += error
            self.log_correction = log_c
        lookup = self._lookup
        p = self._constant_v_per_n if lookup is None else lookup(freq_hz)
        u = target_n * p * _exp(log_c)
        if u > self._limit_v:
            u = self._limit_v
        elif u < 0.0:
            u = 0.0
        self.drive_amplitude_v = u
        self.normalized_n = u / p
        return u


@dataclass(frozen=True)
class DriveProfile:
    """Drive amplitude per N of target (V/N) on a uniform frequency grid `f0_hz + i * df_hz`.

    Linear interpolation between grid points, the end values beyond them. `level_n` is the level it
    was learned at, `repetitions` how many runs went into it.
    """

    f0_hz: float
    df_hz: float
    values_v_per_n: tuple[float, ...]
    level_n: float | None = None
    repetitions: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.f0_hz) and self.f0_hz >= 0):
            raise ControlError(f"f0_hz: expected a finite value >= 0 Hz, got {self.f0_hz!r}")
        if not (math.isfinite(self.df_hz) and self.df_hz > 0):
            raise ControlError(f"df_hz: expected a finite value > 0 Hz, got {self.df_hz!r}")
        values = tuple(float(v) for v in self.values_v_per_n)
        if len(values) < 2:
            raise ControlError(f"values_v_per_n: expected at least 2 points, got {len(values)}")
        bad = [v for v in values if not (math.isfinite(v) and v > 0)]
        if bad:
            raise ControlError(f"values_v_per_n: expected finite values > 0 V/N, got {bad[0]!r}")
        object.__setattr__(self, "values_v_per_n", values)

    @property
    def freq_hz(self) -> NDArray[np.float64]:
        """The grid, Hz."""
        return self.f0_hz + self.df_hz * np.arange(len(self.values_v_per_n))

    def v_per_n(self, freq_hz: float) -> float:
        """Drive per N of target at `freq_hz` (V/N); plain floats, for the cycle loop."""
        x = (freq_hz - self.f0_hz) / self.df_hz
        values = self.values_v_per_n
        if x <= 0.0:
            return values[0]
        i = int(x)
        if i >= len(values) - 1:
            return values[-1]
        frac = x - i
        return values[i] + frac * (values[i + 1] - values[i])

    def save(self, path: str | Path) -> None:
        """Write the profile as JSON, whole (`rig.files.write_whole`)."""
        path = Path(path)
        data = _ProfileFile(f0_hz=self.f0_hz, df_hz=self.df_hz,
                            values_v_per_n=list(self.values_v_per_n), level_n=self.level_n,
                            repetitions=self.repetitions).model_dump()
        write_whole(path, json.dumps(data, indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> DriveProfile:
        """Read a profile written by `save`; `ProfileError` names the file and the bad key."""
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ProfileError(f"{path}: cannot read: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise ProfileError(f"{path}:{exc.lineno}: invalid JSON: {exc.msg}") from None
        try:
            f = _ProfileFile.model_validate(data)
        except ValidationError as exc:
            err = exc.errors(include_url=False)[0]
            key = ".".join(str(p) for p in err["loc"]) or "(top level)"
            msg = "unknown key" if err["type"] == "extra_forbidden" else err["msg"]
            raise ProfileError(f"{path}: {key}: {msg} (got {err['input']!r})") from None
        try:
            return cls(f.f0_hz, f.df_hz, tuple(f.values_v_per_n), f.level_n, f.repetitions)
        except ControlError as exc:
            raise ProfileError(f"{path}: {exc}") from None

    @classmethod
    def learn(cls, freq_hz: ArrayLike, drive_amplitude_v: ArrayLike, target_force_n: ArrayLike,
              previous: DriveProfile | None = None, *, force_amplitude_n: ArrayLike | None = None,
              settings: LearningConfig | None = None) -> DriveProfile:
        """The profile for the next repetition, from one run's recorded arrays (one per cycle).

        Per sample, in the log domain: `log P = log(U / target) + gain * log(target / A)`, so with
        `gain = 1` the drive per N of force achieved (`U / A`) and with `force_amplitude_n=None` the
        drive per N of target the run needed (the feedback's result). The second term is clipped to
        +-`max_step_db`: where the actuator's friction held the force near zero (a dead zone at
        low frequency) `U / A` is no inverse gain, and one run never moves the profile more than
        that from the drive it applied. `A` must be a zero-lag
        estimate of the force amplitude (`rig.stimulus.excitation.tracked_amplitude(...,
        centered=True)`
        on the recorded force and phase), not the causal one the loop records, which lags half a
        window. Samples where the target is below half its maximum (the fades) are left out. The
        samples are averaged per grid bin, empty bins interpolated, and smoothed by a zero-phase
        moving average `smoothing_hz` wide. With `previous`, the result is averaged with it over
        `memory` runs (log domain); grid points the run did not reach keep `previous`'s values.
        """
        f, u, t = (np.asarray(a, dtype=float) for a in (freq_hz, drive_amplitude_v, target_force_n))
        arrays = {"freq_hz": f, "drive_amplitude_v": u, "target_force_n": t}
        if force_amplitude_n is not None:
            arrays["force_amplitude_n"] = np.asarray(force_amplitude_n, dtype=float)
        _check_arrays(arrays)
        bins = ProfileBins(float(t.max(initial=0.0)) if np.all(np.isfinite(t)) else math.nan,
                           settings)
        bins.add(f, u, t, arrays.get("force_amplitude_n"))
        return bins.profile(previous)


class ProfileBins:
    """`DriveProfile.learn` in pieces: the samples of a run added block by block (`add`), the
    profile made at the end (`profile`). Memory is one sum and one count per frequency bin, not per
    sample: a run's length does not matter. `target_max_n` (N) is the run's largest target, known
    before the first block (the fades' samples below half of it are left out)."""

    def __init__(self, target_max_n: float, settings: LearningConfig | None = None) -> None:
        if not (math.isfinite(target_max_n) and target_max_n > 0):
            raise ControlError("target_force_n: expected finite values with a maximum > 0 N")
        self.target_max_n = target_max_n
        self.settings = settings or LearningConfig()
        self._counts = np.zeros(0)
        self._sums = np.zeros(0)
        self._f_min, self._f_max = math.inf, -math.inf

    def add(self, freq_hz: NDArray[np.float64], drive_amplitude_v: NDArray[np.float64],
            target_force_n: NDArray[np.float64],
            force_amplitude_n: NDArray[np.float64] | None = None) -> None:
        """Add samples (one per cycle; Hz, V, N, N): `log P` per sample as `DriveProfile.learn`
        says, summed into its frequency bin."""
        s, f, u, t = self.settings, freq_hz, drive_amplitude_v, target_force_n
        if not np.all(np.isfinite(t)):
            raise ControlError("target_force_n: expected finite values with a maximum > 0 N")
        keep = (t >= 0.5 * self.target_max_n) & (u > 0) & np.isfinite(u) & np.isfinite(f) & \
            (f >= 0)
        log_p = np.log(np.where(keep, u, 1.0) / np.where(keep, t, 1.0))
        if force_amplitude_n is not None:
            a = force_amplitude_n
            keep &= (a > 0) & np.isfinite(a)
            step = s.gain * np.log(np.where(keep, t, 1.0) / np.where(keep, a, 1.0))
            limit = s.max_step_db * _NEPER_PER_DB
            log_p = log_p + np.clip(step, -limit, limit)
        f_keep, log_keep = f[keep], log_p[keep]
        if f_keep.size == 0:
            return
        self._f_min = min(self._f_min, float(f_keep.min()))
        self._f_max = max(self._f_max, float(f_keep.max()))
        bins = np.rint(f_keep / s.resolution_hz).astype(int)   # absolute: bin 0 at 0 Hz
        size = max(self._counts.size, int(bins.max()) + 1)
        self._counts = np.pad(self._counts, (0, size - self._counts.size))
        self._sums = np.pad(self._sums, (0, size - self._sums.size))
        self._counts += np.bincount(bins, minlength=size)
        self._sums += np.bincount(bins, weights=log_keep, minlength=size)

    def profile(self, previous: DriveProfile | None = None) -> DriveProfile:
        """The profile of the samples added (`DriveProfile.learn`'s rules), averaged with
        `previous` over `memory` runs; `ControlError` with fewer than 2 usable samples."""
        s = self.settings
        if self._counts.sum() < 2:
            raise ControlError("drive_amplitude_v: expected at least 2 samples with drive > 0 at "
                               f"full target, got {int(self._counts.sum())}")
        df = s.resolution_hz
        i0, i1 = math.floor(self._f_min / df), math.ceil(self._f_max / df)
        if i1 == i0:
            i1 = i0 + 1
        grid = df * np.arange(i0, i1 + 1)
        pad = max(0, i1 + 1 - self._counts.size)
        counts = np.pad(self._counts, (0, pad))[i0:i1 + 1]
        sums = np.pad(self._sums, (0, pad))[i0:i1 + 1]
        filled = counts > 0
        log_new = np.interp(grid, grid[filled], sums[filled] / counts[filled])
        log_new = _smooth(log_new, max(1, round(s.smoothing_hz / df)))
        repetitions = 1
        if previous is not None:
            lo, hi = min(previous.f0_hz, grid[0]), max(previous.freq_hz[-1], grid[-1])
            i0, i1 = math.floor(lo / df + 1e-9), math.ceil(hi / df - 1e-9)
            full = df * np.arange(i0, i1 + 1)
            log_prev = np.log([previous.v_per_n(x) for x in full])
            inside = (full >= grid[0] - 1e-9) & (full <= grid[-1] + 1e-9)
            known = (full >= previous.f0_hz - 1e-9) & (full <= previous.freq_hz[-1] + 1e-9)
            weight = np.where(known, 1.0 / min(previous.repetitions + 1, s.memory), 1.0)
            log_run = np.interp(full, grid, log_new)
            grid, log_new = full, np.where(inside, (1 - weight) * log_prev + weight * log_run,
                                           log_prev)
            repetitions = previous.repetitions + 1
        return DriveProfile(float(grid[0]), df, tuple(np.exp(log_new).tolist()),
                            self.target_max_n, repetitions)


class _ProfileFile(StrictModel):
    """The JSON layout of a drive-profile file."""

    format: Literal["rig.drive-profile"] = "rig.drive-profile"
    format_version: Literal[1] = 1
    f0_hz: NonNegative
    df_hz: Positive
    values_v_per_n: list[Positive] = Field(min_length=2)
    level_n: Positive | None = None
    repetitions: Annotated[int, Field(ge=0)] = 0


def _smooth(x: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """Centered moving average over `width` points (odd-rounded), normalized at the ends."""
    half = width // 2
    if half == 0 or len(x) < 2:
        return x
    kernel = np.ones(2 * half + 1)
    num = np.convolve(x, kernel, mode="same")
    den = np.convolve(np.ones_like(x), kernel, mode="same")
    return num / den


def _check_arrays(arrays: dict[str, NDArray[np.float64]]) -> None:
    """Same length, one-dimensional, at least one sample."""
    lengths = {name: a.shape for name, a in arrays.items()}
    first_name, first = next(iter(arrays.items()))
    if first.ndim != 1 or first.size == 0:
        raise ControlError(f"{first_name}: expected a non-empty 1-D array, got shape {first.shape}")
    for name, a in arrays.items():
        if a.shape != first.shape:
            raise ControlError(f"{name}: expected shape {first.shape} like {first_name}, "
                               f"got {a.shape} ({lengths})")


@dataclass(frozen=True)
class ControlQuality:
    """Deviation of the force amplitude from the target over the analysis band, dB.

    `max_abs_db`: the largest |deviation|, at `worst_freq_hz`; `rms_db`: root mean square over the
    band (uniform in frequency for a linear chirp); `mean_db`: the mean (a bias); `max_over_db` /
    `max_under_db`: the largest deviation above / below (<= 0) the target. `resolution_hz`: None
    when every sample counts, else the width of the frequency bins the amplitude was averaged over
    first; `points`: samples or bins used.
    """

    max_abs_db: float
    rms_db: float
    mean_db: float
    max_over_db: float
    max_under_db: float
    worst_freq_hz: float
    band_hz: tuple[float, float]
    resolution_hz: float | None
    points: int

    def to_dict(self) -> dict[str, float | int | list[float] | None]:
        """Plain types, for JSON and HDF5 attributes."""
        out = asdict(self)
        out["band_hz"] = list(self.band_hz)
        return out


def control_quality(freq_hz: ArrayLike, force_amplitude_n: ArrayLike, target_force_n: ArrayLike,
                    band_hz: tuple[float, float] = (1.0, 10.0), *,
                    resolution_hz: float | None = None) -> ControlQuality:
    """Control quality of a run from its recorded arrays (one value per cycle).

    Uses the samples with `band_hz[0] <= freq <= band_hz[1]` and a target > 0. By default every
    sample counts, so cycle-to-cycle scatter of the amplitude (stick-slip) counts too. With
    `resolution_hz` (e.g. the FRF's 0.05 Hz) the ratio amplitude / target is first averaged over
    bins of that width, which is what an FRF of that resolution sees. The loop records the causal
    tracking-filter estimate, which lags half a window; for the force actually applied pass a
    zero-lag estimate (`rig.stimulus.excitation.tracked_amplitude(..., centered=True)`).
    """
    f, a, t = (np.asarray(x, dtype=float) for x in (freq_hz, force_amplitude_n, target_force_n))
    _check_arrays({"freq_hz": f, "force_amplitude_n": a, "target_force_n": t})
    lo, hi = (float(b) for b in band_hz)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise ControlError(f"band_hz: expected 0 <= low < high (Hz), got {band_hz!r}")
    if resolution_hz is not None and not (math.isfinite(resolution_hz) and resolution_hz > 0):
        raise ControlError(f"resolution_hz: expected None or a finite value > 0 Hz, "
                           f"got {resolution_hz!r}")
    sel = (f >= lo) & (f <= hi) & (t > 0)
    if not np.any(sel):
        raise ControlError(f"freq_hz: expected samples with a target > 0 inside band_hz {band_hz}, "
                           "got none")
    f_sel, a_sel, t_sel = f[sel], a[sel], t[sel]
    if not np.all(np.isfinite(a_sel)) or a_sel.min() <= 0:
        raise ControlError("force_amplitude_n: expected finite values > 0 N inside the band, got "
                           f"min {a_sel.min()!r}")
    ratio = a_sel / t_sel
    if resolution_hz is not None:
        n_bins = max(1, math.ceil((hi - lo) / resolution_hz - 1e-9))
        bins = np.minimum(np.floor((f_sel - lo) / resolution_hz).astype(int), n_bins - 1)
        counts = np.bincount(bins)
        used = counts > 0
        ratio = (np.bincount(bins, weights=ratio)[used]) / counts[used]
        f_sel = lo + resolution_hz * (np.flatnonzero(used) + 0.5)
    db = 20.0 * np.log10(ratio)
    worst = int(np.argmax(np.abs(db)))
    return ControlQuality(
        max_abs_db=float(abs(db[worst])), rms_db=float(np.sqrt(np.mean(db * db))),
        mean_db=float(db.mean()), max_over_db=float(max(db.max(), 0.0)),
        max_under_db=float(min(db.min(), 0.0)), worst_freq_hz=float(f_sel[worst]),
        band_hz=(lo, hi), resolution_hz=resolution_hz, points=len(db))
