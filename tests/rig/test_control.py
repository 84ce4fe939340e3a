"""rig.stimulus.control: configuration, control quality, drive profiles and learning on cases with
known
answers, and the closed loop on a small SI lab plant with resonance, stick-slip and a frictional,
massive actuator (until `sim.plant` exists, `benchmarks/control.py` measures the pantograph)."""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

import numpy as np
import pytest

from rig.stimulus.control import (
    ControlConfig,
    ControlError,
    DriveProfile,
    ForceController,
    LearningConfig,
    ProfileError,
    control_quality,
)
from rig.stimulus.excitation import ChirpConfig, Excitation, tracked_amplitude
from sim.schema.configfile import ConfigError, parse_model

CYCLE_S = 1e-3


# --- configuration -------------------------------------------------------------------------------

@pytest.mark.parametrize(("text", "match"), [
    ("tracking_periods: 0\n", r"<c>:1: tracking_periods: Input should be greater than or equal"),
    ("tracking_max_window_s: -1\n", r"<c>:1: tracking_max_window_s: Input should be greater"),
    ("initial_drive_v_per_n: 0\n", r"<c>:1: initial_drive_v_per_n: Input should be greater than 0"),
    ("learning:\n  gain: 2\n", r"<c>:2: learning.gain: Input should be less than or equal to 1.5"),
    ("learning:\n  memory: 0\n", r"<c>:2: learning.memory: Input should be greater than or equal"),
    ("learning:\n  resolution: 0.01\n", r"<c>:2: learning.resolution: unknown key"),
    ("learning:\n  max_step_db: 0\n", r"<c>:2: learning.max_step_db: Input should be greater"),
    ("drive_limit: 5\n", r"<c>:1: drive_limit: unknown key"),
    ("quality_band_hz: [5, 2]\n", r"<c>:1: quality_band_hz: expected \[low, high\] with low <"),
])
def test_control_config_rejects_bad_input(text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_model(text, ControlConfig, source="<c>")


# --- control quality -----------------------------------------------------------------------------

def test_quality_of_known_deviations() -> None:
    f = np.linspace(0, 12, 12001)
    target = np.full_like(f, 5.0)
    ripple_db = 0.3 * np.sin(2 * np.pi * f / 0.5)              # 0.3 dB ripple, whole periods
    amp = target * 10 ** ((0.1 + ripple_db) / 20)               # + a 0.1 dB bias
    q = control_quality(f, amp, target)
    assert q.band_hz == (1.0, 10.0)
    assert q.points == np.count_nonzero((f >= 1) & (f <= 10))
    assert q.max_abs_db == pytest.approx(0.4, abs=1e-6)
    assert q.mean_db == pytest.approx(0.1, abs=1e-3)
    assert q.rms_db == pytest.approx(math.sqrt(0.1**2 + 0.3**2 / 2), abs=1e-3)
    assert q.max_over_db == pytest.approx(0.4, abs=1e-6)
    assert q.max_under_db == pytest.approx(-0.2, abs=1e-6)
    assert q.worst_freq_hz == pytest.approx(1.125, abs=1e-3)
    # outside the band a large error does not count; a smaller band sees less ripple
    amp2 = np.where(f > 10.0, 100.0, amp)
    assert control_quality(f, amp2, target).max_abs_db == pytest.approx(0.4, abs=1e-6)
    d = q.to_dict()
    assert d["band_hz"] == [1.0, 10.0] and json.loads(json.dumps(d)) == d


def test_quality_per_bin_averages_scatter_within_a_bin() -> None:
    """Alternating +-1 dB sample to sample (stick-slip scatter): every sample counts 1 dB, the
    0.05 Hz bins of the FRF see the mean ratio, (10^(1/20) + 10^(-1/20)) / 2 -> 0.0066 dB."""
    f = np.linspace(1, 10, 90001)
    amp = 2.0 * 10 ** (np.where(np.arange(f.size) % 2, 1.0, -1.0) / 20)
    target = np.full_like(f, 2.0)
    assert control_quality(f, amp, target).max_abs_db == pytest.approx(1.0)
    binned = control_quality(f, amp, target, resolution_hz=0.05)
    expected = 20 * math.log10((10 ** (1 / 20) + 10 ** (-1 / 20)) / 2)
    assert binned.points == 180 and binned.resolution_hz == 0.05
    assert binned.rms_db == pytest.approx(expected, rel=0.05)


def test_quality_skips_zero_targets_in_the_band() -> None:
    f = np.linspace(1, 10, 1000)
    target = np.where(f < 5, 0.0, 3.0)
    amp = np.where(f < 5, 1.0, 3.0)
    q = control_quality(f, amp, target)
    assert q.max_abs_db == pytest.approx(0.0, abs=1e-12) and q.points == np.count_nonzero(f >= 5)


@pytest.mark.parametrize(("args", "kwargs", "match"), [
    (([1.0, 2.0], [1.0], [1.0, 1.0]), {}, r"force_amplitude_n: expected shape \(2,\)"),
    (([], [], []), {}, r"freq_hz: expected a non-empty 1-D array"),
    (([20.0], [1.0], [1.0]), {}, r"freq_hz: expected samples with a target > 0 inside band_hz"),
    (([2.0], [0.0], [1.0]), {}, r"force_amplitude_n: expected finite values > 0 N"),
    (([2.0], [np.nan], [1.0]), {}, r"force_amplitude_n: expected finite values > 0 N"),
    (([2.0], [1.0], [1.0]), {"band_hz": (5.0, 2.0)}, r"band_hz: expected 0 <= low < high"),
    (([2.0], [1.0], [1.0]), {"resolution_hz": 0.0}, r"resolution_hz: expected None or a finite"),
])
def test_quality_rejects_bad_input(args, kwargs, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ControlError, match=match):
        control_quality(*args, **kwargs)


# --- drive profile -------------------------------------------------------------------------------

def test_profile_interpolates_and_clamps() -> None:
    p = DriveProfile(1.0, 0.5, (0.1, 0.3, 0.2))
    assert p.v_per_n(0.0) == 0.1 and p.v_per_n(1.0) == 0.1
    assert p.v_per_n(1.25) == pytest.approx(0.2)
    assert p.v_per_n(1.75) == pytest.approx(0.25)
    assert p.v_per_n(2.0) == pytest.approx(0.2) and p.v_per_n(50.0) == 0.2
    np.testing.assert_allclose(p.freq_hz, [1.0, 1.5, 2.0])


def test_profile_save_load_roundtrip(tmp_path: Path) -> None:
    p = DriveProfile(0.2, 0.01, tuple(0.1 + 0.001 * np.arange(300)), level_n=7.0, repetitions=3)
    path = tmp_path / "L4-7N.json"
    p.save(path)
    q = DriveProfile.load(path)
    assert q == p
    data = json.loads(path.read_text())
    assert data["format"] == "rig.drive-profile" and data["format_version"] == 1
    assert not list(tmp_path.glob("*.part"))


@pytest.mark.parametrize(("content", "match"), [
    (None, r"x.json: cannot read"),
    ("{not json", r"x.json:1: invalid JSON"),
    ('{"format": "other", "f0_hz": 0, "df_hz": 1, "values_v_per_n": [1, 1]}', r"x.json: format: "),
    ('{"format_version": 2, "f0_hz": 0, "df_hz": 1, "values_v_per_n": [1, 1]}',
     r"x.json: format_version: "),
    ('{"f0_hz": 0, "df_hz": 1, "values_v_per_n": [1, -1]}', r"x.json: values_v_per_n.1: "),
    ('{"f0_hz": 0, "df_hz": 1, "values_v_per_n": [1]}', r"x.json: values_v_per_n: "),
    ('{"f0_hz": 0, "df_hz": 1, "values_v_per_n": [1, 1], "gain": 3}', r"x.json: gain: unknown key"),
])
def test_profile_load_rejects_bad_files(tmp_path: Path, content: str | None, match: str) -> None:
    path = tmp_path / "x.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ProfileError, match=match):
        DriveProfile.load(path)


@pytest.mark.parametrize(("args", "match"), [
    ((-1.0, 0.1, (1.0, 1.0)), r"f0_hz: expected a finite value >= 0 Hz, got -1.0"),
    ((0.0, 0.0, (1.0, 1.0)), r"df_hz: expected a finite value > 0 Hz, got 0.0"),
    ((0.0, 0.1, (1.0,)), r"values_v_per_n: expected at least 2 points, got 1"),
    ((0.0, 0.1, (1.0, math.inf)), r"values_v_per_n: expected finite values > 0 V/N, got inf"),
])
def test_profile_rejects_bad_values(args, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ControlError, match=match):
        DriveProfile(*args)


def _inverse_gain(f: np.ndarray) -> np.ndarray:
    """V/N of a plant with a force drop-out at 2.6 Hz."""
    return 0.1 * (1 + 1.5 * np.exp(-((f - 2.6) / 0.15) ** 2))


def test_learn_recovers_the_inverse_gain_from_drive_and_achieved_force() -> None:
    """A run that missed the target (a lagging loop: 1 dB wrong near the drop-out) still teaches
    the exact inverse gain when the achieved force is given (gain 1); without it, the profile is
    what the run applied per N of target."""
    f = np.linspace(0, 10, 200_001)
    target = 6.0 * np.clip(f / 0.25, 0, 1)                       # a fade-in, then the level
    miss = 10 ** (0.05 * np.sin(2 * np.pi * f / 0.7))           # up to 1 dB error
    drive = target * _inverse_gain(f) * miss
    force = target * miss                                        # force = drive / inverse gain
    settings = LearningConfig(resolution_hz=0.01, smoothing_hz=0.0)
    p = DriveProfile.learn(f, drive, target, force_amplitude_n=force, settings=settings)
    grid = p.freq_hz
    assert grid[0] == pytest.approx(0.12, abs=1e-9) and grid[-1] == pytest.approx(10.0)
    assert p.repetitions == 1 and p.level_n == 6.0
    np.testing.assert_allclose(p.values_v_per_n, _inverse_gain(grid), rtol=2e-3)
    applied = DriveProfile.learn(f, drive, target, settings=settings)
    # (the first bin holds only its upper half: the full target starts at 0.125 Hz)
    np.testing.assert_allclose(applied.values_v_per_n[1:], (_inverse_gain(grid) * 10 ** (
        0.05 * np.sin(2 * np.pi * grid / 0.7)))[1:], rtol=2e-3)


def test_learn_step_is_bounded_where_the_force_stayed_near_zero() -> None:
    """A dead zone: below 1 Hz the actuator's friction held the force at 1 % of the target.
    U / A would ask 100x the drive; the profile moves by max_step_db (6 dB) only."""
    f = np.linspace(0.2, 10, 100_001)
    target = np.full_like(f, 1.0)
    drive = np.full_like(f, 0.2)
    force = np.where(f < 1.0, 0.01, 1.0)
    p = DriveProfile.learn(f, drive, target, force_amplitude_n=force,
                           settings=LearningConfig(smoothing_hz=0.0))
    assert p.v_per_n(0.5) == pytest.approx(0.2 * 10 ** (6 / 20), rel=1e-9)
    assert p.v_per_n(5.0) == pytest.approx(0.2, rel=1e-9)


def test_learn_smoothing_is_zero_phase_and_memory_averages_runs() -> None:
    f = np.linspace(1, 9, 80_001)
    target = np.full_like(f, 2.0)
    drive = target * 0.2
    first = DriveProfile.learn(f, drive, target)
    np.testing.assert_allclose(first.values_v_per_n, 0.2, rtol=1e-12)   # a constant stays put
    # a second run that needed twice the drive above 5 Hz, averaged over 2 runs (geometric)
    drive2 = np.where(f > 5, 0.4, 0.2) * target
    second = DriveProfile.learn(f, drive2, target, first,
                                settings=LearningConfig(memory=2, smoothing_hz=0.0))
    assert second.repetitions == 2
    assert second.v_per_n(7.0) == pytest.approx(0.2 * math.sqrt(2), rel=1e-9)
    assert second.v_per_n(3.0) == pytest.approx(0.2, rel=1e-9)
    # memory 1 (default): the newest run only; the smoothed step is symmetric about 5 Hz
    third = DriveProfile.learn(f, drive2, target, first,
                               settings=LearningConfig(resolution_hz=0.01, smoothing_hz=0.03))
    assert third.v_per_n(7.0) == pytest.approx(0.4, rel=1e-9)
    assert third.v_per_n(5.0) == pytest.approx(math.sqrt(0.2 * 0.4), rel=2e-3)
    assert third.v_per_n(4.99) * third.v_per_n(5.01) == pytest.approx(0.2 * 0.4, rel=5e-3)


def test_learn_keeps_previous_values_where_the_run_did_not_reach() -> None:
    old = DriveProfile(0.0, 0.01, tuple([0.3] * 1001))
    f = np.linspace(2, 4, 20_001)
    new = DriveProfile.learn(f, np.full_like(f, 0.5), np.full_like(f, 1.0), old)
    assert new.v_per_n(1.0) == pytest.approx(0.3) and new.v_per_n(9.0) == pytest.approx(0.3)
    assert new.v_per_n(3.0) == pytest.approx(0.5)
    assert new.freq_hz[0] == pytest.approx(0.0) and new.freq_hz[-1] == pytest.approx(10.0)
    # averaging (memory 2) only where the previous profile knew the plant: beyond its grid the
    # run's values stand alone
    narrow = DriveProfile(2.5, 0.01, tuple([0.3] * 101), repetitions=1)   # 2.5-3.5 Hz
    mixed = DriveProfile.learn(f, np.full_like(f, 0.5), np.full_like(f, 1.0), narrow,
                               settings=LearningConfig(memory=2))
    assert mixed.v_per_n(3.0) == pytest.approx(math.sqrt(0.3 * 0.5), rel=1e-9)
    assert mixed.v_per_n(2.2) == pytest.approx(0.5, rel=1e-9)
    assert mixed.v_per_n(3.8) == pytest.approx(0.5, rel=1e-9)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"drive_amplitude_v": [1.0]}, r"drive_amplitude_v: expected shape \(3,\)"),
    ({"target_force_n": [0.0, 0.0, 0.0]}, r"target_force_n: expected finite values with a maximum"),
    ({"drive_amplitude_v": [0.0, 0.0, 0.0]}, r"drive_amplitude_v: expected at least 2 samples"),
    ({"force_amplitude_n": [1.0, 1.0]}, r"force_amplitude_n: expected shape \(3,\)"),
])
def test_learn_rejects_bad_arrays(kwargs, match: str) -> None:  # type: ignore[no-untyped-def]
    args = {"freq_hz": [1.0, 2.0, 3.0], "drive_amplitude_v": [0.1, 0.1, 0.1],
            "target_force_n": [1.0, 1.0, 1.0]} | kwargs
    with pytest.raises(ControlError, match=match):
        DriveProfile.learn(**args)


# --- controller ----------------------------------------------------------------------------------

def test_controller_inverts_the_measured_gain_at_once_and_respects_its_slew_limit() -> None:
    config = ControlConfig(initial_drive_v_per_n=0.1, max_correction_db_per_s=20.0)
    ctrl = ForceController(config, CYCLE_S)
    # no valid estimate: the initial guess
    assert ctrl.update(1.0, 4.0, False, 0.0, 0.0, 0.0) == pytest.approx(0.4)
    assert ctrl.normalized_n == pytest.approx(4.0)
    # the plant gives 0.5 N per N of normalized command: the goal is twice the drive, reached at
    # 20 dB/s (6.02 dB in 0.30 s), then held exactly
    steps = 0
    while ctrl.update(1.0, 4.0, True, 0.5 * ctrl.normalized_n, ctrl.normalized_n, 0.5) < 0.8 - 1e-9:
        steps += 1
        assert steps < 10_000
    assert steps * CYCLE_S == pytest.approx(20 * math.log10(2) / 20.0, abs=2 * CYCLE_S)
    for _ in range(100):
        assert ctrl.update(1.0, 4.0, True, 0.5 * ctrl.normalized_n, ctrl.normalized_n,
                           0.5) == pytest.approx(0.8, rel=1e-12)
    # the drive limit caps the amplitude; the reference follows what was applied
    lim = ForceController(ControlConfig(drive_limit_v=0.3), CYCLE_S)
    assert lim.update(1.0, 4.0, False, 0.0, 0.0, 0.0) == 0.3
    assert lim.normalized_n == pytest.approx(3.0)


def test_controller_smoothing_time_constant() -> None:
    """correction_time_windows = 2 with 0.5 s windows: a first-order approach with tau = 1 s."""
    ctrl = ForceController(ControlConfig(correction_time_windows=2.0,
                                         max_correction_db_per_s=1000.0), CYCLE_S)
    for _ in range(1000):
        ctrl.update(1.0, 1.0, True, 0.5, 1.0, 0.5)              # c_goal = 2
    assert ctrl.log_correction == pytest.approx(math.log(2) * (1 - math.exp(-1)), rel=2e-3)
    # the same in seconds (added to the windows' part)
    secs = ForceController(ControlConfig(correction_time_s=1.0, max_correction_db_per_s=1000.0),
                           CYCLE_S)
    for _ in range(1000):
        secs.update(1.0, 1.0, True, 0.5, 1.0, 0.5)
    assert secs.log_correction == pytest.approx(math.log(2) * (1 - math.exp(-1)), rel=2e-3)


def test_controller_rejects_bad_cycle() -> None:
    with pytest.raises(ControlError, match=r"cycle_s: expected a finite value > 0 s, got 0"):
        ForceController(ControlConfig(), 0)


# --- closed loop on a lab plant ------------------------------------------------------------------

class LabPlant:
    """A small SI rig, stepped per 1 ms cycle with the drive held (4 semi-implicit Euler substeps).

    Amplifier 8 N/V, 300 Hz first order -> actuator 2 kg, 15 N s/m, Coulomb 0.2 N (static 0.25 N)
    -> stinger 2e5 N/m, 30 N s/m (load cell: its force, 2e-3 N noise, 5e-3 N resolution) -> driven
    mass 35 kg on 7000 N/m, 34 N s/m to the ground, coupled by 2341 N/m, 3 N s/m to an 8 kg mass
    that rubs on the ground (Coulomb 4 N, static 5 N). Stuck, the structure is 35 kg on 9341 N/m:
    2.6 Hz at 3 % damping, and the force-source actuator's force drops out there; sliding, the
    coupled modes move. Stick: a sliding mass whose velocity changes sign stops; a stopped mass
    moves once the other forces on it exceed the static level.
    """

    def __init__(self, seed: int = 0) -> None:
        self.rng = random.Random(seed)
        self.h = CYCLE_S / 4
        self.alpha = 1 - math.exp(-2 * math.pi * 300.0 * self.h)
        self.xa = self.va = self.x1 = self.v1 = self.x2 = self.v2 = self.fa = 0.0
        self.stuck_a = self.stuck_2 = True
        self.true_force_n = 0.0

    def step(self, drive_v: float) -> float:
        h = self.h
        for _ in range(4):
            self.fa += self.alpha * (8.0 * drive_v - self.fa)
            fs = 2e5 * (self.xa - self.x1) + 30.0 * (self.va - self.v1)
            self.va, self.stuck_a = _coulomb(self.va, self.fa - fs - 15.0 * self.va, 2.0, 0.2,
                                             0.25, self.stuck_a, h)
            f12 = 2341.0 * (self.x1 - self.x2) + 3.0 * (self.v1 - self.v2)
            self.v1 += (fs - 7000.0 * self.x1 - 34.4 * self.v1 - f12) / 35.0 * h
            self.v2, self.stuck_2 = _coulomb(self.v2, f12, 8.0, 4.0, 5.0, self.stuck_2, h)
            self.xa += self.va * h
            self.x1 += self.v1 * h
            self.x2 += self.v2 * h
        self.true_force_n = 2e5 * (self.xa - self.x1) + 30.0 * (self.va - self.v1)
        measured = self.true_force_n + self.rng.gauss(0.0, 2e-3)
        return round(measured / 5e-3) * 5e-3


def _coulomb(v: float, force: float, mass: float, kinetic: float, static: float, stuck: bool,
             h: float) -> tuple[float, bool]:
    """One substep of a mass with Coulomb friction: (new velocity, stuck)."""
    if stuck:
        if abs(force) <= static:
            return 0.0, True
        return (force - math.copysign(kinetic, force)) / mass * h, False
    new = v + (force - math.copysign(kinetic, v)) / mass * h
    if new * v <= 0.0:
        return 0.0, True
    return new, False


def _run(level_n: float, chirp: ChirpConfig, feedforward: DriveProfile | None = None,
         seed: int = 0, control: ControlConfig | None = None) -> dict[str, np.ndarray]:
    plant = LabPlant(seed)
    ex = Excitation(chirp, control or ControlConfig(), level_n, CYCLE_S, feedforward)
    n = round(ex.duration_s / CYCLE_S)
    rec = np.empty((n, 6))
    force = 0.0
    for k in range(n):
        drive = ex.step(force)
        force = plant.step(drive)
        rec[k] = (ex.chirp_freq_hz, ex.chirp_phase_rad, ex.target_force_n, ex.drive_amplitude_v,
                  force, plant.true_force_n)
    assert ex.step(force) == 0.0 and ex.done
    f, ph, target, drive_amp, measured, true = rec.T
    return {"freq_hz": f, "target_n": target, "drive_amp_v": drive_amp,
            "true_amp_n": tracked_amplitude(ph, true, centered=True),
            "measured_amp_n": tracked_amplitude(ph, measured, centered=True)}


def _campaign(level_n: float, chirp: ChirpConfig, runs: int, control: ControlConfig | None = None,
              band_hz: tuple[float, float] = (1.0, 10.0)) -> list[dict]:  # type: ignore[type-arg]
    """`runs` repetitions of one level, each learning from the one before (measured force)."""
    profile, out = None, []
    for rep in range(runs):
        r = _run(level_n, chirp, profile, seed=rep, control=control)
        q = control_quality(r["freq_hz"], r["true_amp_n"], r["target_n"], band_hz)
        qb = control_quality(r["freq_hz"], r["true_amp_n"], r["target_n"], band_hz,
                             resolution_hz=0.05)
        out.append({"quality": q, "binned": qb})
        profile = DriveProfile.learn(r["freq_hz"], r["drive_amp_v"], r["target_n"], profile,
                                     force_amplitude_n=r["measured_amp_n"])
    return out


def test_lab_plant_force_drops_out_at_its_resonance() -> None:
    """The plant is a real test: open loop at 1 N (structure stuck), the force per volt dips by
    more than 3 dB near 2.6 Hz."""
    def force_per_volt(freq: float) -> float:
        plant = LabPlant()
        t = np.arange(int(12 / freq / CYCLE_S + 8000)) * CYCLE_S
        ph = 2 * np.pi * freq * t
        f = np.array([plant.step(u) for u in 0.13 * np.sin(ph)])
        return float(tracked_amplitude(ph, f, centered=False)[-1] / 0.13)

    assert 20 * math.log10(force_per_volt(2.62) / force_per_volt(1.5)) < -3.0


def test_closed_loop_holds_1_n_through_the_resonance() -> None:
    """The fast version of the next test: 1-4 Hz at the default rate (0.05 Hz/s), 1 N: the force
    drop-out at 2.6 Hz with the structure stuck; first run and third run (learned)."""
    chirp = ChirpConfig(f_start_hz=1.0, f_stop_hz=4.0, duration_s=60.0, fade_in_s=2.0)
    runs = _campaign(1.0, chirp, 3, band_hz=(1.2, 4.0))
    first, third = runs[0]["quality"], runs[2]["quality"]
    assert first.max_abs_db <= 0.5 and first.rms_db <= 0.1
    assert 2.6 <= first.worst_freq_hz <= 3.0                    # where the force drops out
    assert third.max_abs_db <= 0.25 and third.max_abs_db < 0.7 * first.max_abs_db


@pytest.mark.slow
def test_closed_loop_meets_the_targets_at_the_hardest_level() -> None:
    """1 N: the structure stays stuck (3 % damping: the sharpest drop-out) and the actuator's
    0.2 N friction is a fifth of the level. The first run is within 0.5 dB over 1-10 Hz with RMS
    <= 0.1 dB. The leftover of learned runs is the actuator's stick-slip scattering from one cycle
    to the next near 8.7 Hz, which inverting at once (the default) chases: this plant repeats
    itself from run to run, so a slow correction in learned runs (4 windows) gets the third run
    within 0.25 dB, and does clearly better than the default."""
    default = _campaign(1.0, ChirpConfig(), 3)
    first = default[0]["quality"]  # a first run learns nothing: the same in both campaigns
    assert first.max_abs_db <= 0.5 and first.rms_db <= 0.1
    patient = _campaign(1.0, ChirpConfig(), 3, ControlConfig(correction_time_windows_learned=4))
    assert patient[0]["quality"] == first
    third = patient[2]["quality"]
    assert third.max_abs_db <= 0.25 and third.rms_db <= 0.5 * first.rms_db
    assert patient[2]["binned"].max_abs_db <= 0.1
    assert default[2]["quality"].max_abs_db > 1.5 * third.max_abs_db
    assert default[2]["quality"].max_abs_db < first.max_abs_db


@pytest.mark.slow
@pytest.mark.parametrize("level_n", [3.0, 5.0, 7.0, 9.0, 11.0, 13.0])
def test_closed_loop_meets_the_targets_at_every_level(level_n: float) -> None:
    """The issue's targets at the other six levels, per sample: first run within 0.5 dB over
    1-10 Hz with RMS <= 0.1 dB, and within 0.25 dB from the third repetition on."""
    runs = _campaign(level_n, ChirpConfig(), 3)
    first, third = runs[0]["quality"], runs[2]["quality"]
    assert first.max_abs_db <= 0.5 and first.rms_db <= 0.1
    assert third.max_abs_db <= 0.25 and third.rms_db <= 0.1
