"""The constant-force chirp: the chirp, the tracking filter, and `Excitation` composing them with
the force controller of `rig.stimulus.control`. SI units (s, Hz, rad, N, V).

**Chirp.** Linear in frequency from `f_start_hz` to `f_stop_hz` over `duration_s`; the phase is
integrated from the instantaneous frequency (trapezoidal rule, exact for a linear sweep:
`phi(t) = 2 pi (f0 t + r t^2 / 2)`), so a change of amplitude never moves the phase. The target
force fades in over `fade_in_s` from the start (a raised cosine: the ramp of the first fraction of
a hertz, 0-0.5 Hz with the defaults) and, after the sweep, fades out over `fade_out_s` while the
frequency goes on rising at the same rate, so the band `f_start..f_stop` is swept at full level up
to its top and the fade's energy falls above it (0.1 Hz above with the defaults).

Default duration: 200 s for 0-10 Hz (0.05 Hz/s). The analysis estimates FRFs by Welch with 20 s
segments (0.05 Hz bins, 50 % overlap): 200 s give 19 segments, each sweeping 1 Hz, and a sweep slow
enough for the force loop to follow a resonance's force drop-out (see `docs/control.md`); 100 s
also works (9 segments) at about twice the control error on sharp resonances.

**Tracking filter.** The force's amplitude at the chirp frequency by demodulation against the chirp
phase, averaged over the last `periods` whole periods *of phase*: with `S(phi) = integral of
q cos(phi) dphi`, the in-phase and quadrature parts are `2 (S(phi) - S(phi - 2 pi n)) / (2 pi n)`.
A window of whole periods rejects a constant offset (load-cell zero, static preload) and every
harmonic (stick-slip) exactly for a periodic signal, and its bandwidth (first null at f / n)
follows the frequency down. Below `1 / max_window_s` a whole period no longer fits the window: the
window stays at `max_window_s` (the bandwidth floor), the estimate is flagged not `valid` and the
controller holds its correction, so the drive is the profile's or `initial_drive_v_per_n`'s (the
default fade-in, 10 s, is still rising when the estimate becomes valid, after 6.3 s at 0.32 Hz, so a
poor initial guess is corrected below full level). Step response: a ramp over one window, exact
after it; lag half a window. `tracked_amplitude` is the same estimate on recorded arrays (causal,
or centered: zero lag, for analysis and learning).
"""

from __future__ import annotations

import math
from math import cos as _cos
from math import log10 as _log10
from math import sin as _sin
from math import sqrt as _sqrt
from typing import Annotated

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, model_validator

from rig.stimulus.control import (
    ControlConfig,
    ControlQuality,
    DriveProfile,
    ForceController,
    control_quality,
)
from sim.schema.configfile import KeyProblems, StrictModel

__all__ = [
    "Chirp",
    "ChirpConfig",
    "ControlConfig",
    "ControlQuality",
    "DriveProfile",
    "Excitation",
    "ExcitationError",
    "TrackingFilter",
    "control_quality",
    "tracked_amplitude",
]

_TWO_PI = 2.0 * math.pi
Hz = Annotated[float, Field(ge=0, le=1000, allow_inf_nan=False)]
Seconds = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class ExcitationError(ValueError):
    """An excitation parameter or array is unusable; the message names it."""


class ChirpConfig(StrictModel):
    """The chirp: band (Hz), sweep duration and fades (s)."""

    f_start_hz: Hz = 0.0
    f_stop_hz: Hz = 10.0
    duration_s: Annotated[float, Field(gt=0, allow_inf_nan=False)] = 200.0
    fade_in_s: Seconds = 10.0
    fade_out_s: Seconds = 2.0

    @model_validator(mode="after")
    def _consistent(self) -> ChirpConfig:
        problems = []
        if self.f_stop_hz <= self.f_start_hz:
            problems.append((("f_stop_hz",), f"must exceed f_start_hz = {self.f_start_hz} Hz",
                             self.f_stop_hz))
        if self.fade_in_s > self.duration_s:
            problems.append((("fade_in_s",), f"must not exceed duration_s = {self.duration_s} s",
                             self.fade_in_s))
        if problems:
            raise KeyProblems(problems)
        return self

    @property
    def rate_hz_per_s(self) -> float:
        """Sweep rate, Hz/s."""
        return (self.f_stop_hz - self.f_start_hz) / self.duration_s

    @property
    def total_s(self) -> float:
        """Sweep plus fade-out, s."""
        return self.duration_s + self.fade_out_s


class Chirp:
    """The chirp stepped one cycle at a time; `advance()` moves to the next cycle's command.

    After the k-th `advance()` (k = 0, 1, ...): `time_s = k * cycle_s`, `freq_hz`, `phase_rad`, the
    fade `weight` in [0, 1], and `done` once `time_s` has reached `total_s` (weight 0 then).
    """

    __slots__ = ("_f0", "_fade_in", "_fade_out", "_rate", "_sweep_s", "config", "cycle_s", "done",
                 "freq_hz", "index", "phase_rad", "time_s", "total_s", "weight")

    def __init__(self, config: ChirpConfig, cycle_s: float) -> None:
        _require_cycle(cycle_s)
        self.config = config
        self.cycle_s = cycle_s
        self.total_s = config.total_s
        self._f0 = config.f_start_hz
        self._rate = config.rate_hz_per_s
        self._sweep_s = config.duration_s
        self._fade_in = config.fade_in_s
        self._fade_out = config.fade_out_s
        self.reset()

    def reset(self) -> None:
        """Back to before the first cycle."""
        self.index = -1
        self.time_s = 0.0
        self.freq_hz = self._f0
        self.phase_rad = 0.0
        self.weight = 0.0
        self.done = False

    def advance(self) -> None:
        """Next cycle: time, frequency, phase (integrated), fade weight."""
        self.index += 1
        t = self.index * self.cycle_s
        f = self._f0 + self._rate * t
        if self.index > 0:
            self.phase_rad += math.pi * (self.freq_hz + f) * self.cycle_s
        self.time_s = t
        self.freq_hz = f
        w = 1.0
        if t < self._fade_in:
            w = 0.5 - 0.5 * _cos(math.pi * t / self._fade_in)
        if t >= self._sweep_s:
            late = t - self._sweep_s
            if late >= self._fade_out:
                w = 0.0
                self.done = True
            else:
                w *= 0.5 + 0.5 * _cos(math.pi * late / self._fade_out)
        self.weight = w


class TrackingFilter:
    """Amplitude at the chirp phase over the last `periods` whole periods (module docstring).

    `update(phase_rad, value, reference)` once per cycle, phase non-decreasing. After it:
    `amplitude` (of `value`'s component at the phase), `in_phase` / `quadrature` (its sin / cos
    parts), `reference` (the mean of `reference` over the same window, weighted by phase),
    `window_s` and `valid` (the window spans its whole periods). Preallocated ring buffers of
    `max_window_s / cycle_s` entries; no allocation per call.
    """

    __slots__ = ("_count", "_head", "_last_c", "_last_r", "_last_s", "_mask", "_max_age", "_phase",
                 "_start", "_sum_c", "_sum_r", "_sum_s", "amplitude", "cycle_s", "in_phase",
                 "periods", "quadrature", "reference", "span_rad", "valid", "window_s")

    def __init__(self, periods: int, max_window_s: float, cycle_s: float) -> None:
        _require_cycle(cycle_s)
        if not (isinstance(periods, int) and periods >= 1):
            raise ExcitationError(f"periods: expected an integer >= 1, got {periods!r}")
        if not (math.isfinite(max_window_s) and max_window_s >= 2 * cycle_s):
            raise ExcitationError(f"max_window_s: expected >= 2 cycles ({2 * cycle_s} s), "
                                  f"got {max_window_s!r}")
        self.periods = periods
        self.cycle_s = cycle_s
        self.span_rad = _TWO_PI * periods
        self._max_age = math.ceil(max_window_s / cycle_s - 1e-9)
        size = 1 << (self._max_age + 1).bit_length()      # a power of two > max_age + 1
        self._mask = size - 1
        self._phase = [0.0] * size
        self._sum_c = [0.0] * size
        self._sum_s = [0.0] * size
        self._sum_r = [0.0] * size
        self.reset()

    def reset(self) -> None:
        """Forget everything."""
        self._head = 0
        self._start = 0
        self._count = 0
        self._last_c = self._last_s = self._last_r = 0.0
        self.amplitude = self.in_phase = self.quadrature = self.reference = 0.0
        self.window_s = 0.0
        self.valid = False

    def update(self, phase_rad: float, value: float, reference: float) -> None:
        """Add one sample and re-estimate over the window ending at it."""
        c = value * _cos(phase_rad)
        s = value * _sin(phase_rad)
        mask = self._mask
        ph = self._phase
        sum_c, sum_s, sum_r = self._sum_c, self._sum_s, self._sum_r
        head = self._head
        count = self._count
        if count == 0:
            ph[head] = phase_rad
            sum_c[head] = sum_s[head] = sum_r[head] = 0.0
            self._start = head
            count = self._count = 1
        else:
            new = (head + 1) & mask
            half = 0.5 * (phase_rad - ph[head])
            ph[new] = phase_rad
            sum_c[new] = sum_c[head] + (c + self._last_c) * half
            sum_s[new] = sum_s[head] + (s + self._last_s) * half
            sum_r[new] = sum_r[head] + (reference + self._last_r) * half
            head = self._head = new
            if count <= self._max_age:
                count = self._count = count + 1
        self._last_c = c
        self._last_s = s
        self._last_r = reference
        # the window start: the last stored sample at or before phase - span, not older than allowed
        goal = phase_rad - self.span_rad
        j = self._start
        age = (head - j) & mask
        if age >= count:
            age = count - 1
            j = (head - age) & mask
        nxt = (j + 1) & mask
        while age > 1 and ph[nxt] <= goal:
            j = nxt
            nxt = (j + 1) & mask
            age -= 1
        self._start = j
        pj = ph[j]
        if pj <= goal and age >= 1:
            gap = ph[nxt] - pj
            frac = (goal - pj) / gap if gap > 0.0 else 0.0
            cj, sj, rj = sum_c[j], sum_s[j], sum_r[j]
            c0 = cj + frac * (sum_c[nxt] - cj)
            s0 = sj + frac * (sum_s[nxt] - sj)
            r0 = rj + frac * (sum_r[nxt] - rj)
            span = self.span_rad
            self.window_s = (age - frac) * self.cycle_s
            self.valid = True
        else:
            c0, s0, r0 = sum_c[j], sum_s[j], sum_r[j]
            span = phase_rad - pj
            self.window_s = age * self.cycle_s
            self.valid = False
            if span <= 0.0:
                self.amplitude = self.in_phase = self.quadrature = 0.0
                self.reference = reference
                return
        scale = 2.0 / span
        b = (sum_c[head] - c0) * scale
        a = (sum_s[head] - s0) * scale
        self.in_phase = a
        self.quadrature = b
        self.amplitude = _sqrt(a * a + b * b)
        self.reference = (sum_r[head] - r0) / span


def tracked_amplitude(phase_rad: ArrayLike, signal: ArrayLike, *, periods: int = 1,
                      centered: bool = True) -> NDArray[np.float64]:
    """The tracking filter's amplitude on recorded arrays: the window of `periods` whole periods of
    phase ends at each sample (`centered=False`, what the loop computes, minus its `max_window_s`
    cap) or is centred on it (`centered=True`: no lag). NaN where the window leaves the record.
    `phase_rad` must be strictly increasing (the chirp's, after its first cycle)."""
    ph = np.asarray(phase_rad, dtype=float)
    x = np.asarray(signal, dtype=float)
    if ph.ndim != 1 or ph.shape != x.shape or ph.size < 2:
        raise ExcitationError(f"signal: expected a 1-D array like phase_rad {ph.shape} with at "
                              f"least 2 samples, got {x.shape}")
    if not np.all(np.diff(ph) > 0):
        raise ExcitationError("phase_rad: expected strictly increasing values")
    if not (isinstance(periods, int) and periods >= 1):
        raise ExcitationError(f"periods: expected an integer >= 1, got {periods!r}")
    span = _TWO_PI * periods
    half = 0.5 * np.diff(ph)

    def cumulative(g: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.concatenate(([0.0], np.cumsum((g[1:] + g[:-1]) * half)))

    sum_c, sum_s = cumulative(x * np.cos(ph)), cumulative(x * np.sin(ph))
    hi = ph + 0.5 * span if centered else ph
    lo = hi - span
    b = (np.interp(hi, ph, sum_c) - np.interp(lo, ph, sum_c)) * (2.0 / span)
    a = (np.interp(hi, ph, sum_s) - np.interp(lo, ph, sum_s)) * (2.0 / span)
    out = np.hypot(a, b)
    out[(lo < ph[0]) | (hi > ph[-1])] = np.nan
    return out


class Excitation:
    """Chirp + tracking filter + force controller: one `step` per cycle from the loop thread.

    `step(force_n)` takes the force measured in the cycle that just ended (the response to the
    command returned by the previous `step`; the first call's force is ignored) and returns the
    next cycle's drive command (V). After it, the attributes describe that returned command:
    `time_s` (k * cycle_s, 0 for the first), `chirp_freq_hz`, `chirp_phase_rad`, `target_force_n`
    (level x fade), `drive_amplitude_v`; `force_amplitude_n` is the tracking filter's estimate up to
    the force just passed (causal, lag half a window). `done` turns True (and `step` returns 0 V)
    once the chirp and its fade-out are over; `duration_s` is their length. No allocation, logging
    or I/O per call; the loop owns the limits and the ramp to zero. `control_quality_db()` gives
    the run's (max, RMS) deviation for the stop record.
    """

    def __init__(self, chirp: ChirpConfig, control: ControlConfig, level_n: float, cycle_s: float,
                 feedforward: DriveProfile | None = None) -> None:
        if not (isinstance(level_n, int | float) and math.isfinite(level_n) and level_n > 0):
            raise ExcitationError(f"level_n: expected a finite force > 0 N, got {level_n!r}")
        self.level_n = float(level_n)
        self.cycle_s = cycle_s
        self.chirp = Chirp(chirp, cycle_s)
        self.filter = TrackingFilter(control.tracking_periods, control.tracking_max_window_s,
                                     cycle_s)
        self.controller = ForceController(control, cycle_s, feedforward)
        self.duration_s = self.chirp.total_s
        self._band_lo, self._band_hi = control.quality_band_hz
        self.reset()

    def reset(self) -> None:
        """Back to before the first cycle (same configuration and feedforward)."""
        self.chirp.reset()
        self.filter.reset()
        self.controller.reset()
        self.time_s = self.chirp_freq_hz = self.chirp_phase_rad = 0.0
        self.target_force_n = self.force_amplitude_n = self.drive_amplitude_v = 0.0
        self.drive_v = 0.0
        self.done = False
        self._quality_max_db = 0.0
        self._quality_sum_sq = 0.0
        self._quality_count = 0

    def step(self, force_n: float) -> float:
        """This cycle's measured force (N) -> the next drive command (V)."""
        if self.done:
            return 0.0
        filt = self.filter
        ctrl = self.controller
        chirp = self.chirp
        if chirp.index >= 0:
            # the attributes still describe the command whose response `force_n` is
            filt.update(self.chirp_phase_rad, force_n, ctrl.normalized_n)
            amp = self.force_amplitude_n = filt.amplitude
            if (self.target_force_n == self.level_n and filt.valid and amp > 0.0
                    and self._band_lo <= self.chirp_freq_hz <= self._band_hi):
                dev = 20.0 * _log10(amp / self.level_n)
                self._quality_sum_sq += dev * dev
                self._quality_count += 1
                if abs(dev) > self._quality_max_db:
                    self._quality_max_db = abs(dev)
        chirp.advance()
        self.time_s = chirp.time_s
        freq = self.chirp_freq_hz = chirp.freq_hz
        phase = self.chirp_phase_rad = chirp.phase_rad
        if chirp.done:
            self.done = True
            self.target_force_n = self.drive_amplitude_v = self.drive_v = 0.0
            return 0.0
        target = self.target_force_n = self.level_n * chirp.weight
        amplitude = self.drive_amplitude_v = ctrl.update(
            freq, target, filt.valid, filt.amplitude, filt.reference, filt.window_s)
        drive = self.drive_v = amplitude * _sin(phase)
        return drive

    def control_quality_db(self) -> tuple[float, float]:
        """(max |deviation|, RMS deviation) in dB of the force amplitude from the level so far,
        over the cycles at full level inside `quality_band_hz` with a valid estimate: the causal
        estimate the loop records, sample by sample (`rig.stimulus.control.control_quality` on the
        recorded arrays agrees up to their one-row offset). (nan, nan) before the band."""
        if self._quality_count == 0:
            return (math.nan, math.nan)
        return (self._quality_max_db, math.sqrt(self._quality_sum_sq / self._quality_count))


def _require_cycle(cycle_s: float) -> None:
    if not (isinstance(cycle_s, int | float) and math.isfinite(cycle_s) and cycle_s > 0):
        raise ExcitationError(f"cycle_s: expected a finite period > 0 s, got {cycle_s!r}")

