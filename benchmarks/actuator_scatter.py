"""Open-loop scatter of the force amplitude from one period to the next, at about 1 N, against the
actuator's dry friction: what no amplitude controller can remove (docs/plant.md, the actuator).

    python benchmarks/actuator_scatter.py [--plant configs/plant/pantograph.yaml]
        [--friction 0.5 0.4 0.05 0.04] [--level-n 1]

For each (static, kinetic) pair (N) the plant's `exciter.actuator` friction is replaced, and a sine
of constant drive amplitude (calibrated to `level_n` of true force) at 1.499 Hz and 9.091 Hz (whole
periods of the 1 ms cycle) drives the safe scenario, seed 1. Over the second half of the run, the
first-harmonic amplitude of the plant's true force per period: min / max / standard deviation in dB
of its mean. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from sim.plant import Plant
from sim.plant_config import PlantConfig, load_plant

ROOT = Path(__file__).resolve().parent.parent
PERIODS_S = (0.667, 0.110)       # 1.499 Hz and 9.091 Hz: whole numbers of 1 ms cycles


def _with_friction(config: PlantConfig, static_n: float, kinetic_n: float) -> PlantConfig:
    """`config` with the actuator's friction replaced (validated: static >= kinetic >= 0)."""
    actuator = config.exciter.actuator
    if actuator is None:
        raise ValueError("exciter.actuator: expected a stinger exciter's actuator, got none")
    actuator = type(actuator)(**{**actuator.model_dump(), "static_friction_n": static_n,
                                 "kinetic_friction_n": kinetic_n})
    return config.model_copy(update={"exciter": config.exciter.model_copy(
        update={"actuator": actuator})})


def _period_amplitudes(config: PlantConfig, period_s: float, drive_v: float,
                       seconds: float) -> np.ndarray:
    """First-harmonic amplitude (N) of the true force in each period of the run's second half."""
    plant = Plant(config, "safe", 1)
    per = round(period_s / config.cycle_s)
    n = per * math.ceil(seconds / period_s)
    w = 2.0 * math.pi / per
    force = np.empty(n)
    for k in range(n):
        plant.step(drive_v * math.sin(w * k))
        force[k] = plant.true_force_n
    steady = force[n // 2 // per * per:].reshape(-1, per)
    phase = w * np.arange(per)
    return 2.0 / per * np.hypot(steady @ np.cos(phase), steady @ np.sin(phase))


def scatter(config: PlantConfig, period_s: float, level_n: float) -> dict[str, float]:
    """The calibrated drive and the per-period scatter at one frequency."""
    seconds = max(30.0, 60 * period_s)
    drive_v = 0.2 * level_n
    for _ in range(3):                                   # the drive that gives level_n on average
        drive_v *= level_n / _period_amplitudes(config, period_s, drive_v, seconds / 3).mean()
    amps = _period_amplitudes(config, period_s, drive_v, seconds)
    db = 20.0 * np.log10(amps / amps.mean())
    return {"freq_hz": round(1.0 / period_s, 3), "drive_v": round(drive_v, 4),
            "mean_n": round(float(amps.mean()), 4), "periods": len(amps),
            "min_db": round(float(db.min()), 3), "max_db": round(float(db.max()), 3),
            "std_db": round(float(db.std()), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default=str(ROOT / "configs/plant/pantograph.yaml"))
    parser.add_argument("--friction", nargs="*", type=float, default=[0.5, 0.4, 0.05, 0.04],
                        help="static kinetic pairs, N")
    parser.add_argument("--level-n", type=float, default=1.0)
    args = parser.parse_args()
    if len(args.friction) % 2:
        parser.error("--friction: expected static kinetic pairs, got an odd count")
    config = load_plant(args.plant)
    pairs = list(zip(args.friction[::2], args.friction[1::2], strict=True))
    print(json.dumps({"plant": args.plant, "level_n": args.level_n, "runs": [
        {"static_n": s, "kinetic_n": k,
         "scatter": [scatter(_with_friction(config, s, k), p, args.level_n) for p in PERIODS_S]}
        for s, k in pairs]}, indent=1))


if __name__ == "__main__":
    main()
