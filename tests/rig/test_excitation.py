"""rig.stimulus.excitation: the chirp against its closed form, the tracking filter against exact
amplitudes
and a second (vectorized) implementation, and Excitation on plants whose answer is known."""

from __future__ import annotations

import math
import tracemalloc
from collections.abc import Callable

import numpy as np
import pytest

from rig.stimulus.control import ControlConfig, DriveProfile
from rig.stimulus.excitation import (
    Chirp,
    ChirpConfig,
    Excitation,
    ExcitationError,
    TrackingFilter,
    control_quality,
    tracked_amplitude,
)
from rig.stimulus.learning import learn_profile
from sim.schema.configfile import ConfigError, parse_model

CYCLE_S = 1e-3


# --- chirp ---------------------------------------------------------------------------------------

@pytest.mark.parametrize(("text", "match"), [
    ("f_start_hz: 5\nf_stop_hz: 2\n", r"<t>:2: f_stop_hz: must exceed f_start_hz = 5.0 Hz \(got 2"),
    ("duration_s: 10\nfade_in_s: 12\n", r"<t>:2: fade_in_s: must not exceed duration_s"),
    ("duration_s: 0\n", r"<t>:1: duration_s: Input should be greater than 0"),
    ("fade_out_s: -1\n", r"<t>:1: fade_out_s: Input should be greater than or equal to 0"),
    ("f_stop_hz: .inf\n", r"<t>:1: f_stop_hz: "),
    ("f_stop: 10\n", r"<t>:1: f_stop: unknown key"),
])
def test_chirp_config_rejects_bad_input(text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_model(text, ChirpConfig, source="<t>")


def test_chirp_defaults_suit_the_analysis() -> None:
    c = ChirpConfig()
    assert (c.f_start_hz, c.f_stop_hz, c.duration_s) == (0.0, 10.0, 200.0)
    assert c.rate_hz_per_s == pytest.approx(0.05)
    # the fade-in is the ramp of the first fraction of a hertz, well below the 1 Hz analysis band
    assert c.rate_hz_per_s * c.fade_in_s <= 0.5
    assert c.total_s == pytest.approx(202.0)


def test_chirp_phase_and_frequency_follow_the_closed_form() -> None:
    config = ChirpConfig(f_start_hz=0.5, f_stop_hz=8.0, duration_s=30.0, fade_in_s=2.0,
                         fade_out_s=1.0)
    chirp = Chirp(config, CYCLE_S)
    r = config.rate_hz_per_s
    times, freqs, phases, weights = [], [], [], []
    while not chirp.done:
        chirp.advance()
        times.append(chirp.time_s)
        freqs.append(chirp.freq_hz)
        phases.append(chirp.phase_rad)
        weights.append(chirp.weight)
    t = np.array(times)
    np.testing.assert_allclose(t, np.arange(len(t)) * CYCLE_S, rtol=0, atol=1e-12)
    np.testing.assert_allclose(freqs, 0.5 + r * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(phases, 2 * np.pi * (0.5 * t + 0.5 * r * t**2), rtol=0, atol=1e-8)
    w = np.array(weights)
    at = {x: round(x / CYCLE_S) for x in (0.0, 1.0, 2.0, 15.0, 30.0, 30.5)}
    assert w[at[0.0]] == 0.0
    assert w[at[1.0]] == pytest.approx(0.5, abs=1e-12)          # raised cosine, half way
    assert w[at[2.0]] == 1.0 and w[at[15.0]] == 1.0 and w[at[30.0]] == 1.0
    assert w[at[30.5]] == pytest.approx(0.5, abs=1e-12)
    assert w[-1] == 0.0 and t[-1] == pytest.approx(31.0, abs=1e-9)
    assert np.all(np.diff(w[: at[2.0]]) > 0) and np.all(np.diff(w[at[30.0]:]) < 0)
    # during the fade-out the sweep goes on past f_stop at the same rate
    assert freqs[at[30.5]] == pytest.approx(8.0 + 0.5 * r)


# --- tracking filter -----------------------------------------------------------------------------

def _run_filter(filt: TrackingFilter, phase: np.ndarray, x: np.ndarray,
                ref: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    amp, valid, mean_ref = np.empty(len(x)), np.empty(len(x), bool), np.empty(len(x))
    ref = np.ones(len(x)) if ref is None else ref
    for k, (p, v, r) in enumerate(zip(phase.tolist(), x.tolist(), ref.tolist(), strict=True)):
        filt.update(p, v, r)
        amp[k], valid[k], mean_ref[k] = filt.amplitude, filt.valid, filt.reference
    return amp, valid, mean_ref


@pytest.mark.parametrize("freq_hz", [0.3, 1.0, 2.6, 10.0])
def test_filter_rejects_offset_and_harmonics_exactly(freq_hz: float) -> None:
    """A whole period of phase: DC, 2nd, 3rd, 5th harmonics do not bias the fundamental."""
    t = np.arange(int(3.5 / freq_hz / CYCLE_S)) * CYCLE_S
    ph = 2 * np.pi * freq_hz * t
    x = (2.0 * np.sin(ph + 0.7) + 0.8 + 0.3 * np.sin(2 * ph) + 0.5 * np.sin(3 * ph + 0.2)
         + 0.2 * np.cos(5 * ph))
    amp, valid, _ = _run_filter(TrackingFilter(1, 4.0, CYCLE_S), ph, x)
    after = t >= 1.0 / freq_hz + CYCLE_S
    assert valid[after].all() and not valid[t < 1.0 / freq_hz - CYCLE_S].any()
    # trapezoidal sums over 1000/f samples per period: error O((2 pi f dt)^2)
    tol = 2e-5 * max(1.0, (freq_hz / 1.0) ** 2)
    np.testing.assert_allclose(amp[after], 2.0, rtol=tol)


def test_filter_below_its_floor_is_flagged_and_bounded() -> None:
    """0.2 Hz: a period (5 s) is longer than the 4 s window; the estimate is marked invalid."""
    t = np.arange(int(12 / CYCLE_S)) * CYCLE_S
    ph = 2 * np.pi * 0.2 * t
    amp, valid, _ = _run_filter(TrackingFilter(1, 4.0, CYCLE_S), ph, np.sin(ph))
    assert not valid.any()
    assert np.all(amp[t > 4.0] < 2.5)


def test_filter_step_response_is_a_ramp_over_one_window() -> None:
    f = 2.0
    t = np.arange(int(3.0 / CYCLE_S)) * CYCLE_S
    ph = 2 * np.pi * f * t
    t_step = 1.5
    x = np.where(t < t_step, 1.0, 3.0) * np.sin(ph + 0.4)
    amp, _, _ = _run_filter(TrackingFilter(1, 4.0, CYCLE_S), ph, x)
    k = round(t_step / CYCLE_S)
    period = round(1 / f / CYCLE_S)
    assert amp[k - 1] == pytest.approx(1.0, rel=1e-4)
    assert amp[k + period + 1] == pytest.approx(3.0, rel=1e-4)   # exact after one window
    # in between the in-phase and quadrature sums ramp (with a 2f ripple of a partial period):
    # bounded by the two levels, near the mean half way (lag of the filter: half a window)
    assert np.all((amp[k: k + period] > 0.98) & (amp[k: k + period] < 3.02))
    assert amp[k + period // 2] == pytest.approx(2.0, rel=0.05)


def test_filter_two_periods_halve_the_bandwidth() -> None:
    f = 1.0
    t = np.arange(int(4.0 / CYCLE_S)) * CYCLE_S
    ph = 2 * np.pi * f * t
    x = np.where(t < 1.0, 1.0, 2.0) * np.sin(ph)
    amp, valid, _ = _run_filter(TrackingFilter(2, 4.0, CYCLE_S), ph, x)
    assert not valid[int(1.9 / CYCLE_S)] and valid[int(2.1 / CYCLE_S)]
    assert amp[int(2.0 / CYCLE_S)] == pytest.approx(1.5, rel=0.01)  # half of a 2 s window
    assert amp[int(3.1 / CYCLE_S)] == pytest.approx(2.0, rel=1e-4)


def test_filter_matches_the_vectorized_estimate_on_a_noisy_chirp() -> None:
    """Second method: `tracked_amplitude(centered=False)` (numpy cumulative sums) on the same
    data gives the same numbers wherever the online window spans its whole period."""
    rng = np.random.default_rng(3)
    chirp = Chirp(ChirpConfig(f_start_hz=0.0, f_stop_hz=10.0, duration_s=20.0), CYCLE_S)
    ph = []
    while not chirp.done:
        chirp.advance()
        ph.append(chirp.phase_rad)
    phase = np.array(ph)
    x = (1 + 0.5 * np.sin(0.3 * np.arange(len(phase)) * CYCLE_S)) * np.sin(phase + 1.0)
    x += 0.3 + 0.05 * rng.standard_normal(len(x))
    ref = 2.0 + np.cos(phase / 50)
    online, valid, mean_ref = _run_filter(TrackingFilter(1, 4.0, CYCLE_S), phase, x, ref)
    offline = tracked_amplitude(phase[1:], x[1:], centered=False)
    ok = valid[1:] & np.isfinite(offline)
    assert ok.sum() > 0.8 * len(x)
    np.testing.assert_allclose(online[1:][ok], offline[ok], rtol=0, atol=1e-9)
    assert np.all(np.abs(mean_ref[valid] - 2.0) <= 1.0 + 1e-12)


def test_centered_estimate_has_no_lag_on_an_amplitude_ramp() -> None:
    """Envelope 1 + 0.1 t at 3 Hz: the centered window has no lag, the causal one lags half a
    window (1/6 s); the boxcar leaves a 2f ripple of the order slope / (2 pi f) around both."""
    f, slope = 3.0, 0.1
    t = np.arange(int(12.0 / CYCLE_S)) * CYCLE_S
    ph = 2 * np.pi * f * t
    envelope = 1.0 + slope * t
    x = envelope * np.sin(ph)
    centered = tracked_amplitude(ph, x, centered=True)
    causal = tracked_amplitude(ph, x, centered=False)
    ok = np.isfinite(centered) & np.isfinite(causal)
    ripple = slope / (2 * np.pi * f)
    lagged = envelope - slope * 0.5 / f
    assert np.max(np.abs(centered[ok] - envelope[ok])) < ripple
    assert np.max(np.abs(causal[ok] - lagged[ok])) < ripple
    assert abs(np.mean(centered[ok] - envelope[ok])) < 1e-4
    assert abs(np.mean(causal[ok] - lagged[ok])) < 1e-4


@pytest.mark.parametrize(("make", "match"), [
    (lambda: TrackingFilter(0, 4.0, CYCLE_S), r"periods: expected an integer >= 1, got 0"),
    (lambda: TrackingFilter(1, 0.001, CYCLE_S), r"max_window_s: expected >= 2 cycles"),
    (lambda: TrackingFilter(1, 4.0, 0.0), r"cycle_s: expected a finite period > 0 s, got 0.0"),
    (lambda: tracked_amplitude([0.0, 1.0], [1.0]), r"signal: expected a 1-D array like phase_rad"),
    (lambda: tracked_amplitude([0.0, 0.0, 1.0], [1.0, 2.0, 3.0]),
     r"phase_rad: expected strictly increasing"),
    (lambda: tracked_amplitude([0.0, 1.0], [1.0, 2.0], periods=0), r"periods: expected an integer"),
])
def test_filter_rejects_bad_input(make, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ExcitationError, match=match):
        make()


# --- excitation ----------------------------------------------------------------------------------

def _drive(ex: Excitation, plant: Callable[[float], float]) -> dict[str, np.ndarray]:
    """Run `ex` on `plant(drive) -> force` until done, the loop's way round."""
    rows = []
    force = 0.0
    while True:
        drive = ex.step(force)
        if ex.done:
            break
        rows.append((ex.time_s, ex.chirp_freq_hz, ex.chirp_phase_rad, ex.target_force_n,
                     ex.force_amplitude_n, ex.drive_amplitude_v, drive,
                     ex.controller.log_correction))
        force = plant(drive)
    names = ("time_s", "freq_hz", "phase_rad", "target_n", "amplitude_n", "drive_amp_v", "drive_v",
             "log_correction")
    cols = np.array(rows).T
    return dict(zip(names, cols, strict=True))


def test_excitation_holds_a_pure_gain_plant_exactly_whatever_the_initial_guess() -> None:
    """Force = 37 N/V x drive (3.7x the initial guess): the estimate is valid once a whole period
    is stored (2.8 s), the correction jumps 11 dB at 40 dB/s and a window later (< 1.5 s) the
    estimate-and-invert law holds the level to round-off, from 2 Hz (8 s) on for sure."""
    chirp = ChirpConfig(f_start_hz=0.0, f_stop_hz=10.0, duration_s=40.0, fade_in_s=2.0)
    control = ControlConfig(initial_drive_v_per_n=0.1, quality_band_hz=(2.0, 10.0))
    ex = Excitation(chirp, control, 7.0, CYCLE_S)
    rec = _drive(ex, lambda u: 37.0 * u)
    band = (rec["freq_hz"] >= 2.0) & (rec["time_s"] <= chirp.duration_s)
    db = 20 * np.log10(rec["amplitude_n"][band] / rec["target_n"][band])
    assert np.max(np.abs(db)) < 5e-3
    np.testing.assert_allclose(rec["drive_amp_v"][band], 7.0 / 37.0, rtol=2e-4)
    q_max, q_rms = ex.control_quality_db()
    assert q_max < 5e-3 and q_rms < q_max
    assert ex.duration_s == pytest.approx(42.0)
    assert len(rec["time_s"]) == round(42.0 / CYCLE_S)
    assert ex.step(1.0) == 0.0 and ex.done


def test_excitation_phase_never_jumps_when_the_amplitude_changes() -> None:
    """A plant whose gain jumps every second: the amplitude moves, the phase is the closed form."""
    chirp = ChirpConfig(f_start_hz=0.0, f_stop_hz=10.0, duration_s=20.0, fade_in_s=2.0)
    ex = Excitation(chirp, ControlConfig(), 3.0, CYCLE_S)
    state = {"k": 0}

    def plant(u: float) -> float:
        state["k"] += 1
        return u * (10.0 if (state["k"] // 1000) % 2 else 25.0)

    rec = _drive(ex, plant)
    t = rec["time_s"]
    np.testing.assert_allclose(rec["phase_rad"], 2 * np.pi * 0.5 * 0.5 * t**2, atol=1e-8)
    np.testing.assert_allclose(rec["drive_v"], rec["drive_amp_v"] * np.sin(rec["phase_rad"]),
                               atol=1e-12)
    assert np.ptp(rec["drive_amp_v"][t > 5]) > 0.1   # the amplitude did move


def test_excitation_recovers_from_a_gain_step_within_a_window_and_the_slew_limit() -> None:
    chirp = ChirpConfig(f_start_hz=2.0, f_stop_hz=3.0, duration_s=20.0, fade_in_s=1.0)
    control = ControlConfig(max_correction_db_per_s=40.0)
    ex = Excitation(chirp, control, 5.0, CYCLE_S)
    state = {"k": 0}

    def plant(u: float) -> float:
        state["k"] += 1
        return u * (20.0 if state["k"] < 10_000 else 10.0)

    rec = _drive(ex, plant)
    t = rec["time_s"]
    # a window (0.4 s) to see the step, 6 dB at 40 dB/s (0.15 s), then the window's partial-period
    # ripple while the drive moves inside it dies out: within 0.2 dB after 0.7 s, 0.01 after 1.5 s
    full = (t > 2.0) & (t <= chirp.duration_s)
    t, db = t[full], 20 * np.log10(rec["amplitude_n"][full] / rec["target_n"][full])
    assert np.max(np.abs(db[t > 10.7])) < 0.2
    assert np.max(np.abs(db[t > 11.5])) < 0.01
    assert np.min(db[(t > 10.0) & (t < 10.7)]) < -2.0     # the step was seen
    # and never faster than the slew limit allows
    step_db = np.abs(np.diff(20 * np.log10(rec["drive_amp_v"][full] / rec["target_n"][full])))
    assert step_db.max() <= 40.0 * CYCLE_S * (1 + 1e-9)


def test_excitation_uses_the_feedforward_profile_from_the_first_cycle() -> None:
    """With an exact profile of a frequency-dependent gain the correction stays at 1 and the
    force at the level; what remains in the estimate is the boxcar's 2f ripple while the drive
    amplitude changes within a window (of the order (dU/dt) / (2 pi f U))."""
    grid = np.linspace(0, 10.5, 1051)
    gain = 20.0 / (1 + 0.5 * np.exp(-((grid - 2.6) / 0.2) ** 2))   # N/V: a force drop-out

    def gain_at(f: float) -> float:
        return float(np.interp(f, grid, gain))

    profile = DriveProfile(0.0, 0.01, tuple((1 / gain).tolist()))
    chirp = ChirpConfig(duration_s=60.0, fade_in_s=2.0)
    ex = Excitation(chirp, ControlConfig(), 4.0, CYCLE_S, feedforward=profile)
    rec = _drive(ex, lambda u: gain_at(ex.chirp_freq_hz) * u)
    band = (rec["freq_hz"] >= 1.0) & (rec["time_s"] <= chirp.duration_s)
    db = 20 * np.log10(rec["amplitude_n"][band] / rec["target_n"][band])
    assert np.max(np.abs(db)) < 0.05
    assert np.max(np.abs(rec["log_correction"][band])) < 0.005


@pytest.mark.parametrize(("level", "cycle", "match"), [
    (0.0, CYCLE_S, r"level_n: expected a finite force > 0 N, got 0.0"),
    (float("nan"), CYCLE_S, r"level_n: expected a finite force > 0 N, got nan"),
    (1.0, -1e-3, r"cycle_s: expected a finite period > 0 s, got -0.001"),
])
def test_excitation_rejects_bad_input(level: float, cycle: float, match: str) -> None:
    with pytest.raises(ExcitationError, match=match):
        Excitation(ChirpConfig(), ControlConfig(), level, cycle)


def test_step_allocates_nothing_that_survives_and_returns_plain_floats() -> None:
    profile = DriveProfile(0.0, 0.5, (0.1, 0.2, 0.15) * 8)
    ex = Excitation(ChirpConfig(duration_s=30.0), ControlConfig(), 5.0, CYCLE_S, profile)
    force = 0.0
    for _ in range(6000):                                   # warm up past the first window
        force = 30.0 * ex.step(force)
    assert type(ex.step(force)) is float
    for name in ("time_s", "chirp_freq_hz", "chirp_phase_rad", "target_force_n",
                 "force_amplitude_n", "drive_amplitude_v"):
        assert type(getattr(ex, name)) is float, name
    tracemalloc.start()
    try:
        before, _ = tracemalloc.get_traced_memory()
        for _ in range(20_000):
            force = 30.0 * ex.step(force)
        after, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert after - before < 1024


def test_online_quality_agrees_with_control_quality_on_the_recorded_rows() -> None:
    """A plant with a force drop-out and no feedforward: visible errors, the same two ways."""
    chirp = ChirpConfig(duration_s=40.0, fade_in_s=2.0)
    ex = Excitation(chirp, ControlConfig(), 2.0, CYCLE_S)
    assert all(math.isnan(x) for x in ex.control_quality_db())
    def plant(u: float) -> float:
        return 10.0 * u / (1 + 0.8 * math.exp(-(((ex.chirp_freq_hz - 3) / 0.1) ** 2)))

    rec = _drive(ex, plant)
    # the loop's row k: the state that produced drive k, and the estimate up to force k - 1
    q = control_quality(rec["freq_hz"][:-1], np.maximum(rec["amplitude_n"][1:], 1e-12),
                        rec["target_n"][:-1])
    q_max, q_rms = ex.control_quality_db()
    assert q.max_abs_db > 0.1
    assert q_max == pytest.approx(q.max_abs_db, rel=1e-3)
    assert q_rms == pytest.approx(q.rms_db, rel=1e-2)


def test_learn_profile_from_recorded_rows_recovers_the_inverse_gain() -> None:
    """Rows as the loop records them (row k: the state that produced drive k and the force of
    cycle k), with a flat-phase row first and a ramp whose stimulus columns stand still last: the
    learned profile is the plant's inverse gain, drop-out included, wherever the drive changes
    slowly within a window."""
    def gain(f: float) -> float:
        return 20.0 / (1 + 0.6 * math.exp(-(((f - 3.0) / 0.1) ** 2)))    # N/V

    ex = Excitation(ChirpConfig(duration_s=60.0, fade_in_s=2.0), ControlConfig(), 3.0, CYCLE_S)
    rows, force = [], 0.0
    while True:
        drive = ex.step(force)
        if ex.done:
            break
        force = gain(ex.chirp_freq_hz) * drive
        rows.append((ex.chirp_freq_hz, ex.chirp_phase_rad, force, ex.drive_amplitude_v,
                     ex.target_force_n))
    rows += [(*rows[-1][:2], 0.0, *rows[-1][3:])] * 200          # the ramp to zero
    rows = [(0.0, 0.0, 0.0, 0.0, 0.0), *rows]    # a row before the first step (a 0 Hz start)
    f, ph, q, u, t = np.array(rows).T
    profile = learn_profile(f, ph, q, u, t)
    grid = np.arange(1.0, 9.9, 0.01)       # (below: the correction's first jump, at 0.6 Hz)
    learned = np.array([profile.v_per_n(x) for x in grid])
    # (1.5 %: at 0.17 Hz/s the centred window averages the gain over 0.055 Hz of the drop-out)
    np.testing.assert_allclose(learned, [1 / gain(x) for x in grid], rtol=0.015)
