"""Force-amplitude control: cost of `Excitation.step` and control quality on the simulated plant.

    python benchmarks/control.py [--plant configs/plant/pantograph.yaml] [--scenarios safe ...]
        [--levels 1 3 5 7 9 11 13] [--repetitions 4] [--duration-s 200] [--jobs 2] [--quick]
        [--control '{"correction_time_windows_learned": 4, "learning": {"smoothing_hz": 0.1}}']

Prints JSON:
- `step_cost`: microseconds per `Excitation.step` (median of 20 blocks of 10 000 calls on a
  pure-gain plant, 1-10 Hz, the estimate valid) against a baseline measured in the same run (a
  bare sine generator stepped through a method call: phase, frequency, one `math.sin`), their
  ratio, and the 5 us budget.
- `closed_loop` (when the plant file exists): for each scenario and level, `repetitions` runs of the
  default chirp, each learning its drive profile from the one before (`learn_profile` on the
  recorded channels, as a campaign does). Per run the control quality over 1-10 Hz from the
  zero-lag amplitude of the *measured* force (`tracked_amplitude(..., centered=True)`: what a
  campaign can compute) and of the plant's *true* force, per sample and per 0.05 Hz bin, and the
  online figure the loop records. `targets` checks the issue's: first run max <= 0.5 dB and RMS
  <= 0.1 dB; from the third run on max <= 0.25 dB (true force, per sample). `--control` (JSON)
  sets `ControlConfig` keys for a study (default: the defaults).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from rig.stimulus.control import ControlConfig, DriveProfile, control_quality
from rig.stimulus.excitation import ChirpConfig, Excitation, tracked_amplitude
from rig.stimulus.learning import learn_profile

ROOT = Path(__file__).resolve().parent.parent
LEVELS_N = (1.0, 3.0, 5.0, 7.0, 9.0, 11.0, 13.0)
BLOCK = 10_000


class _BareSine:
    """The baseline: the least a chirp generator does per cycle."""

    def __init__(self, cycle_s: float) -> None:
        self.cycle_s, self.phase, self.freq, self.amplitude = cycle_s, 0.0, 0.0, 1.0

    def step(self, force_n: float) -> float:
        f = self.freq + 0.05 * self.cycle_s
        self.phase += math.pi * (self.freq + f) * self.cycle_s
        self.freq = f
        return self.amplitude * math.sin(self.phase)


def _us_per_call(step, blocks: int = 20) -> float:  # type: ignore[no-untyped-def]
    times = []
    force = 0.0
    for _ in range(blocks):
        start = time.perf_counter()
        for _ in range(BLOCK):
            force = 30.0 * step(force)
        times.append((time.perf_counter() - start) / BLOCK * 1e6)
    return statistics.median(times)


def step_cost() -> dict[str, float]:
    # 1-10 Hz over 400 s: the estimate is valid and its window moves every call, as in a run
    ex = Excitation(ChirpConfig(f_start_hz=1.0, duration_s=400.0), ControlConfig(), 5.0, 1e-3)
    for _ in range(5000):                       # past the first valid window
        ex.step(30.0 * ex.drive_v)
    ours = _us_per_call(ex.step)
    base = _us_per_call(_BareSine(1e-3).step)
    return {"excitation_us": ours, "bare_sine_us": base, "ratio": ours / base, "budget_us": 5.0}


def _one_run(plant, chirp: ChirpConfig, control: ControlConfig,  # type: ignore[no-untyped-def]
             level_n: float, profile: DriveProfile | None
             ) -> tuple[dict[str, np.ndarray], Excitation]:
    ex = Excitation(chirp, control, level_n, plant.cycle_s, profile)
    n = round(ex.duration_s / plant.cycle_s)
    cols = np.empty((6, n))
    force, k = 0.0, 0
    step, plant_step = ex.step, plant.step
    while k < n:
        drive = step(force)
        force, _ = plant_step(drive)
        cols[:, k] = (ex.chirp_freq_hz, ex.chirp_phase_rad, ex.target_force_n,
                      ex.drive_amplitude_v, force, plant.true_force_n)
        k += 1
    names = ("freq_hz", "phase_rad", "target_n", "drive_amp_v", "force_n", "true_force_n")
    return dict(zip(names, cols, strict=True)), ex


def _quality(freq, amp, target, resolution=None) -> dict:  # type: ignore[no-untyped-def]
    q = control_quality(freq, amp, target, resolution_hz=resolution)
    return {"max_abs_db": round(q.max_abs_db, 4), "rms_db": round(q.rms_db, 4),
            "worst_freq_hz": round(q.worst_freq_hz, 3)}


def _chain(args: tuple[str, str, float, int, float, str]
           ) -> list[dict]:  # type: ignore[type-arg]
    """One scenario and level: the repetitions in order, each learning from the previous one."""
    from sim.plant import Plant, load_plant

    plant_path, scenario, level_n, repetitions, duration_s, control_json = args
    config = load_plant(plant_path)
    chirp = ChirpConfig(duration_s=duration_s)
    control = ControlConfig.model_validate_json(control_json)
    profile, out = None, []
    for rep in range(1, repetitions + 1):
        plant = Plant(config, scenario, seed=rep)
        start = time.perf_counter()
        rec, ex = _one_run(plant, chirp, control, level_n, profile)
        seconds = time.perf_counter() - start
        f, ph, target = rec["freq_hz"], rec["phase_rad"], rec["target_n"]
        measured = tracked_amplitude(ph, rec["force_n"], centered=True)
        true = tracked_amplitude(ph, rec["true_force_n"], centered=True)
        online_max, online_rms = ex.control_quality_db()
        out.append({
            "scenario": scenario, "level_n": level_n, "repetition": rep,
            "feedforward": profile is not None, "run_s": round(seconds, 2),
            "true": _quality(f, true, target), "measured": _quality(f, measured, target),
            "true_per_0.05hz": _quality(f, true, target, 0.05),
            "online": {"max_abs_db": round(online_max, 4), "rms_db": round(online_rms, 4)},
            "drive_amplitude_v_max": round(float(rec["drive_amp_v"].max()), 3)})
        profile = learn_profile(f, ph, rec["force_n"], rec["drive_amp_v"], target, profile,
                                settings=control.learning)
    return out


def _targets(runs: list[dict]) -> dict:  # type: ignore[type-arg]
    first = [r for r in runs if r["repetition"] == 1]
    later = [r for r in runs if r["repetition"] >= 3]
    return {
        "first_run_max_le_0.5_db": all(r["true"]["max_abs_db"] <= 0.5 for r in first),
        "first_run_rms_le_0.1_db": all(r["true"]["rms_db"] <= 0.1 for r in first),
        "learned_max_le_0.25_db_from_rep_3": all(r["true"]["max_abs_db"] <= 0.25 for r in later)
        if later else None,
        "worst_first_run": max(first, key=lambda r: r["true"]["max_abs_db"], default=None),
        "worst_learned": max(later, key=lambda r: r["true"]["max_abs_db"], default=None),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default=str(ROOT / "configs/plant/pantograph.yaml"))
    parser.add_argument("--scenarios", nargs="*", default=None, help="default: all in the file")
    parser.add_argument("--levels", nargs="*", type=float, default=list(LEVELS_N))
    parser.add_argument("--repetitions", type=int, default=4)
    parser.add_argument("--duration-s", type=float, default=ChirpConfig().duration_s)
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--control", default="{}",
                        help="ControlConfig keys as JSON (default: the defaults)")
    parser.add_argument("--quick", action="store_true", help="step cost only")
    args = parser.parse_args()
    control = ControlConfig.model_validate_json(args.control)   # bad keys fail here, not in a job

    report: dict = {"step_cost": step_cost()}  # type: ignore[type-arg]
    if not args.quick:
        if not Path(args.plant).exists():
            report["closed_loop"] = {"skipped": f"no plant file at {args.plant}"}
        else:
            from sim.plant import load_plant

            scenarios = args.scenarios or list(load_plant(args.plant).scenarios)
            chains = [(args.plant, s, lv, args.repetitions, args.duration_s, args.control)
                      for s in scenarios for lv in args.levels]
            start = time.perf_counter()
            with ProcessPoolExecutor(max_workers=args.jobs) as pool:
                runs = [r for chain in pool.map(_chain, chains) for r in chain]
            report["closed_loop"] = {
                "plant": args.plant, "chirp": ChirpConfig(duration_s=args.duration_s).model_dump(),
                "control": control.model_dump(),
                "wall_s": round(time.perf_counter() - start, 1),
                "targets": _targets(runs), "runs": runs}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
