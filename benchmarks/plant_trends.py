"""The damage trends a plant can produce: linear limits and open-loop chirp runs per level.

What `docs/plant.md` quotes for `configs/plant/pantograph.yaml`, reproducible:

- linear: modes of the frictionless and fully-stuck structure per scenario (`sim.plant_linear`),
  and the band mean of |X_S - X_D| (m/N, 1-7 Hz) of each limit: the paper's Section 4.3 predicts
  the error to move from the frictionless one towards the fully-stuck one as beta grows.
- runs: for each scenario, level Q0 and repetition (seed), a linear chirp 0 -> 10 Hz of constant
  force amplitude, open loop (`--mode direct`: the force acts on the driven mass, no controller
  needed; `stinger`: the drive through the exciter, its force then not constant), its Welch FRF
  (`analysis.frf`, 0.05 Hz), the repetitions combined and tested with Eq. (28)
  (`analysis.damage`, its defaults: magnitude spread per frequency, 1-7 Hz, z at 99.7 %).

Prints JSON: per scenario and level, beta = friction / Q0, the band error |X_S - X_D| (m/N) and
eps of Eq. (28) with its detection.

    python benchmarks/plant_trends.py [--repetitions 6] [--seconds 100] [--levels 1 3 ... 13]
"""

from __future__ import annotations

import argparse
import json
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from analysis.damage import combine_repetitions, detect
from analysis.frf import frf_with_coherence
from sim.plant import Plant, load_plant
from sim.plant_linear import modes, receptance

ROOT = Path(__file__).resolve().parents[1]
BAND_HZ = (1.0, 7.0)


def linear_limits(path: Path) -> dict:
    """Modes and band errors of the frictionless and fully-stuck limits, per scenario."""
    config = load_plant(path)
    f = np.linspace(*BAND_HZ, 601)
    out: dict = {"modes": {}, "band_error_m_per_n": {}}
    for scenario in config.scenarios:
        out["modes"][scenario] = {
            limit: {"freq_hz": np.round(m.freq_hz, 3).tolist(),
                    "damping_ratio": np.round(m.damping_ratio, 4).tolist()}
            for limit, m in (("frictionless", modes(config, scenario)),
                             ("fully_stuck", modes(config, scenario, stuck=True)))}
    for scenario in config.scenarios[1:]:
        out["band_error_m_per_n"][scenario] = {
            limit: float(np.mean(np.abs(receptance(config, scenario, f, stuck=stuck)
                                        - receptance(config, "safe", f, stuck=stuck))))
            for limit, stuck in (("frictionless", False), ("fully_stuck", True))}
    return out


def one_run(job: tuple[str, str, float, int, float, str]) -> tuple[str, float, int, object]:
    """One open-loop chirp run -> its Welch FRF estimate."""
    path, scenario, level_n, seed, seconds, mode = job
    config = load_plant(path)
    config = config.model_copy(update={"exciter": config.exciter.model_copy(
        update={"mode": mode})})
    plant = Plant(config, scenario, seed)
    t = np.arange(round(seconds / plant.cycle_s)) * plant.cycle_s
    fade = np.clip(t / 2.0, 0, 1) * np.clip((seconds - t) / 2.0, 0, 1)
    drive = level_n / config.exciter.amplifier.force_gain_n_per_v * fade * np.sin(
        np.pi * 10.0 / seconds * t**2)
    force, x = np.empty(t.size), np.empty(t.size)
    for k, u in enumerate(drive.tolist()):
        force[k], x[k] = plant.step(u)
    return scenario, level_n, seed, frf_with_coherence(force, x, 1.0 / plant.cycle_s,
                                                       band_hz=BAND_HZ)


def trends(path: Path, levels: list[float], repetitions: int, seconds: float, mode: str,
           workers: int) -> list[dict]:
    """Eq. (28) per damage scenario and level from `repetitions` seeded runs of each."""
    config = load_plant(path)
    jobs = [(str(path), s, q, 1000 * i + 100 * round(q) + r, seconds, mode)
            for i, s in enumerate(config.scenarios) for q in levels for r in range(repetitions)]
    with Pool(workers) as pool:
        runs = pool.map(one_run, jobs)
    by = {}
    for scenario, level_n, seed, est in runs:
        by.setdefault((scenario, level_n), {})[f"{scenario}-{level_n:g}-{seed}"] = est
    friction = sum(j.kinetic_n for j in config.joints())
    out = []
    for scenario in config.scenarios[1:]:
        for q in levels:
            safe, damaged = (combine_repetitions(by[s, q]) for s in ("safe", scenario))
            d = detect(safe, damaged, scenario=scenario, level_n=q, friction_force_n=friction,
                       band_hz=BAND_HZ)
            out.append({"scenario": scenario, "level_n": q, "beta": d.beta,
                        "band_error_m_per_n": d.error_eq27, "eps_eq28": d.error,
                        "detected": d.detected})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=ROOT / "configs/plant/pantograph.yaml")
    parser.add_argument("--levels", type=float, nargs="+", default=[1, 3, 5, 7, 9, 11, 13])
    parser.add_argument("--repetitions", type=int, default=6)
    parser.add_argument("--seconds", type=float, default=100.0)
    parser.add_argument("--mode", choices=["direct", "stinger"], default="direct")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    result = {"config": str(args.config), "mode": args.mode, "repetitions": args.repetitions,
              "seconds": args.seconds, "linear": linear_limits(args.config),
              "runs": trends(args.config, args.levels, args.repetitions, args.seconds,
                             args.mode, args.workers)}
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
