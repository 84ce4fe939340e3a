"""Benchmark of `sim.plant` on the pantograph: microseconds per cycle, against an event-driven
`solve_ivp` integration of the same equations over the same seconds, and their agreement.

Per scenario: a chirp drive 0 -> 10 Hz (1.4 V, about 7 N) through the stinger with every sensor,
noise and the ambient force on, once cold (`cold_run_s`: with the first-time matrix exponentials)
and again after `reset()` with each `step` timed on its own (median, p99, mean), the fraction of
cycles that took the event path; then the first `--reference-s` seconds again through
`sim.plant_reference.reference_run` (DOP853, rtol 1e-11) with the drive and ambient force the
plant applied, its time per cycle and the largest deviation of any DOF relative to its peak.
`matvec_us`, the cost of one bare state-update product in the same run, says how busy the machine
was. Prints JSON.

    python benchmarks/plant.py [--seconds 20] [--reference-s 2] [--config PATH]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from sim.plant import Plant, load_plant
from sim.plant_reference import reference_run

ROOT = Path(__file__).resolve().parents[1]


def chirp(seconds: float, cycle_s: float, amplitude_v: float) -> list[float]:
    """A linear chirp 0 -> 10 Hz over `seconds`, faded in over 1 s."""
    t = np.arange(round(seconds / cycle_s)) * cycle_s
    return (amplitude_v * np.clip(t, 0, 1) * np.sin(np.pi * 10.0 / seconds * t**2)).tolist()


def matvec_us(plant: Plant, repeat: int = 20000) -> float:
    """Median cost of one np.dot of the plant's cycle matrix, us (machine load indicator)."""
    p = plant.assembly
    m = np.random.default_rng(0).standard_normal((p.n_state + 3 * len(p.contacts) + 2, p.n_z))
    z, out = np.zeros(p.n_z), np.zeros(m.shape[0])
    t0 = time.perf_counter()
    for _ in range(repeat):
        np.dot(m, z, out=out)
    return (time.perf_counter() - t0) / repeat * 1e6


def scenario(config_path: Path, name: str, seconds: float, reference_s: float) -> dict:
    config = load_plant(config_path)
    plant = Plant(config, name, seed=1)
    drive = chirp(seconds, plant.cycle_s, 1.4)
    t0 = time.perf_counter()
    for u in drive:  # cold: every stick configuration's matrices computed on first use
        plant.step(u)
    cold_s = time.perf_counter() - t0
    plant.reset()  # warm: the caches stay, the run restarts
    times = np.empty(len(drive))
    applied, ambient = np.empty(len(drive)), np.empty(len(drive))
    x = np.empty((len(drive), len(plant.labels)))
    clock = time.perf_counter_ns
    for k, u in enumerate(drive):
        t0 = clock()
        plant.step(u)
        times[k] = clock() - t0
        applied[k], ambient[k], x[k] = plant.drive_v, plant.ambient_n, plant.displacements_m
    us = times / 1000.0
    n_ref = round(reference_s / plant.cycle_s)
    t0 = time.perf_counter()
    ref = reference_run(plant.assembly, list(plant.friction_levels_n), plant.cycle_s,
                        applied[:n_ref], ambient[:n_ref])
    ref_us = (time.perf_counter() - t0) / n_ref * 1e6
    deviation = float(np.max(np.abs(x[:n_ref] - ref)) / np.max(np.abs(ref)))
    return {
        "scenario": name,
        "cycles": len(drive),
        "step_us": {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)),
                    "mean": float(us.mean()), "max": float(us.max())},
        "cold_run_s": cold_s,
        "event_cycle_fraction": plant.event_cycles / len(drive),
        "stick_configurations": plant.stick_configurations,
        "run_100s_s": float(us.mean()) * 1e-6 * 100.0 / plant.cycle_s,
        "reference": {"seconds": reference_s, "step_us": ref_us,
                      "speedup": ref_us / float(us[:n_ref].mean()),
                      "max_deviation_rel_peak": deviation},
        "matvec_us": matvec_us(plant),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--reference-s", type=float, default=2.0)
    parser.add_argument("--config", type=Path, default=ROOT / "configs/plant/pantograph.yaml")
    args = parser.parse_args()
    config = load_plant(args.config)
    results = [scenario(args.config, s, args.seconds, args.reference_s) for s in config.scenarios]
    print(json.dumps({"benchmark": "plant", "config": str(args.config), "results": results},
                     indent=2))


if __name__ == "__main__":
    main()
