"""Benchmark of one simulated run through the whole chain, in virtual time (issue 3's speed figure).

    python benchmarks/acquire.py [--sweep-s 100] [--level-n 7] [--repeat 3]

A run of a `--sweep-s` chirp on the simulated pantograph (`configs/plant/pantograph.yaml`): plant,
excitation and control, the loop and the HDF5 recorder, through `rig.loop.cycle.run_once`, as
`rig acquire --virtual` runs it. Baselines in the same invocation, over the same number of cycles:
the plant alone (`Plant.step` in a bare loop) and the plant with the excitation (`step` of both, no
loop, no recorder). Prints one JSON object: wall seconds (median of `--repeat`), per-cycle cost (us)
of each, and the ratios. Target (issue 3): a 100 s run in <= 2 s.

Channels (issue 15): the same run with the default table (force and displacement) and with one and
three simulated accelerometers added (`input: model`, the demo-channels' pan head, bar tip and
frame), interleaved in the same process: their wall time and the cost of each added channel per
cycle (target <= 1 us) from the medians and from the fastest run of each table (the least
disturbed by a shared machine's steal time), and the three-channel run's time per 100 s (target
<= 2.5 s).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from rig.backends.sim import SimBackend
from rig.loop.cycle import run_once
from rig.loop.limits import Limits
from rig.recorder import Recorder
from rig.stimulus.control import ControlConfig
from rig.stimulus.excitation import ChirpConfig, Excitation
from sim.plant import Plant, load_plant
from sim.schema.channels import DEFAULT_TABLE, Channel

PLANT = Path(__file__).parents[1] / "configs" / "plant" / "pantograph.yaml"
LIMITS = Limits(max_force_n=60.0, max_displacement_m=0.05, max_drive_v=10.0,
                max_drive_slew_v_per_s=2000.0)


ACCELEROMETERS = tuple(
    Channel(name=name, quantity="acceleration", unit="m/s^2", node=node, noise=0.002,
            resolution=0.0001)
    for name, node in (("head", "pan-head"), ("tip", "bar-vertical"), ("frame", "frame")))
TABLES = {"2": DEFAULT_TABLE, "3": DEFAULT_TABLE + ACCELEROMETERS[:1],
          "5": DEFAULT_TABLE + ACCELEROMETERS}
"""The channel tables compared, by their number of channels."""


def _full_run(chirp: ChirpConfig, level_n: float, folder: Path, k: int,
              table: tuple[Channel, ...] = DEFAULT_TABLE) -> tuple[float, int]:
    plant = load_plant(PLANT)
    excitation = Excitation(chirp, ControlConfig(), level_n, plant.cycle_s)
    recorder = Recorder(folder / f"run{k}-{len(table)}.h5", config_yaml="benchmark: true\n",
                        metadata={"benchmark": "acquire"})
    t0 = time.perf_counter()
    result = run_once(SimBackend(plant, "safe", seed=k, channels=table), excitation, recorder,
                      limits=LIMITS, realtime=False, ramp_s=0.2, table=table)
    return time.perf_counter() - t0, result.cycles


def _plant_only(cycles: int) -> float:
    plant = Plant(load_plant(PLANT), "safe", seed=0)
    t0 = time.perf_counter()
    step = plant.step
    for k in range(cycles):
        step(0.5 if (k // 100) % 2 else -0.5)
    return time.perf_counter() - t0


def _plant_and_excitation(chirp: ChirpConfig, level_n: float, cycles: int) -> float:
    config = load_plant(PLANT)
    plant = Plant(config, "safe", seed=0)
    excitation = Excitation(chirp, ControlConfig(), level_n, config.cycle_s)
    force = 0.0
    t0 = time.perf_counter()
    for _ in range(cycles):
        force = plant.step(excitation.step(force))[0]
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep-s", type=float, default=100.0)
    parser.add_argument("--level-n", type=float, default=7.0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    chirp = ChirpConfig(duration_s=args.sweep_s)
    walls: dict[str, list[float]] = {n: [] for n in TABLES}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):   # interleaved: the same load for every table
            for n, table in TABLES.items():
                seconds, cycles = _full_run(chirp, args.level_n, Path(tmp), k, table)
                walls[n].append(seconds)
    runs = [(w, cycles) for w in walls["2"]]
    by_table = {n: statistics.median(w) for n, w in walls.items()}
    best = {n: min(w) for n, w in walls.items()}  # the least disturbed (steal time) of each
    wall = statistics.median(w for w, _ in runs)
    cycles = runs[0][1]
    plant_s = statistics.median(_plant_only(cycles) for _ in range(args.repeat))
    both_s = statistics.median(_plant_and_excitation(chirp, args.level_n, cycles)
                               for _ in range(args.repeat))
    us = 1e6 / cycles
    print(json.dumps({
        "sweep_s": args.sweep_s, "simulated_s": cycles * 1e-3, "cycles": cycles,
        "load_1min": os.getloadavg()[0],
        "full_run_wall_s": round(wall, 3),
        "full_run_wall_s_per_100s_of_sweep": round(wall * 100.0 / args.sweep_s, 3),
        "target_s_per_100s": 2.0,
        "us_per_cycle": {"full_run": round(wall * us, 2), "plant_only": round(plant_s * us, 2),
                         "plant_and_excitation": round(both_s * us, 2)},
        "ratio_full_to_plant_and_excitation": round(wall / both_s, 3),
        "channels": {
            "full_run_wall_s": {n: round(w, 3) for n, w in by_table.items()},
            "us_per_cycle_per_added_channel": {
                n: round((by_table[n] - by_table["2"]) * us / (int(n) - 2), 3)
                for n in by_table if n != "2"},
            "us_per_cycle_per_added_channel_of_the_fastest_runs": {
                n: round((best[n] - best["2"]) * us / (int(n) - 2), 3) for n in best if n != "2"},
            "target_us_per_added_channel": 1.0,
            "three_channel_wall_s_per_100s_of_sweep": round(by_table["3"] * 100.0
                                                            / args.sweep_s, 3),
            "target_three_channel_s_per_100s": 2.5,
            "ratio_three_to_two": round(by_table["3"] / by_table["2"], 3),
        },
    }, indent=1))


if __name__ == "__main__":
    main()
