"""`rig plan` on local processes and on a local Dask cluster of 1 and 2 workers.

A small campaign on the simulated pantograph (safe and bolt-removed, `--levels` levels, chirps of
`--seconds` s, 5 s Welch segments) predicted with `--seeds` open-loop runs per scenario and level:
2 x levels x seeds tasks. Times, in the same process, `rig.plan.predict` on a local pool of
`--workers` processes (the default path) and on a `distributed.LocalCluster` of 1 and of 2
one-thread worker processes (its start-up timed apart), checks that every result equals the local
one, and measures the cluster path's cost per task with `--trivial` tasks that do nothing
(`abs(0)`) on the 2-worker cluster and on the local pool. Prints JSON: seconds, the ratio of the
2-worker cluster to the local pool (the issue's target: <= 1.10 on 2 cores) and the per-task
costs (ms).

    python benchmarks/cluster.py [--levels 2] [--seeds 3] [--seconds 24] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from distributed import LocalCluster

from rig.config import load_campaign
from rig.plan import predict
from sim.schema.executor import LocalExecutor, connect

ROOT = Path(__file__).resolve().parents[1]


def campaign_text(levels: int, seconds: float) -> str:
    """The benchmark's campaign (levels spread over 1-13 N)."""
    values = ", ".join(f"{1 + 12 * i / max(1, levels - 1):g}" for i in range(levels))
    return (f"name: bench-cluster\n"
            f"rig: {{backend: sim, plant: {ROOT / 'configs/plant/pantograph.yaml'}, seed: 3}}\n"
            "scenarios: [{name: safe}, {name: bolt-removed}]\nreference: safe\n"
            f"levels_n: [{values}]\nrepetitions: 3\nfriction_force_n: 15\n"
            f"chirp: {{f_start_hz: 0, f_stop_hz: 10, duration_s: {seconds}, fade_in_s: 3, "
            "fade_out_s: 1}\n"
            "limits: {max_force_n: 60, max_displacement_m: 0.05, max_drive_v: 10, "
            "max_drive_slew_v_per_s: 2000}\n"
            "analysis: {band_hz: [1, 7], resolution_hz: 0.2}\n")


def timed(fn, *args, **kw):
    """(result, wall seconds)."""
    start = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=24.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--trivial", type=int, default=200)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(campaign_text(args.levels, args.seconds))
        campaign = load_campaign(path)
        local, local_s = timed(predict, campaign, seeds=args.seeds, workers=args.workers)
        trivial = [(0,)] * args.trivial
        _, pool_trivial_s = timed(LocalExecutor(args.workers).map, abs, trivial)
        out: dict[str, object] = {
            "tasks": 2 * args.levels * args.seeds, "seconds_per_chirp": args.seconds,
            "local_workers": args.workers, "local_s": round(local_s, 2),
            "local_pool_ms_per_trivial_task": round(1e3 * pool_trivial_s / args.trivial, 2)}
        for n in (1, 2):
            start = time.perf_counter()
            with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                              dashboard_address=":0") as cluster:
                executor = connect(cluster.scheduler_address)
                out[f"cluster{n}_startup_s"] = round(time.perf_counter() - start, 2)
                try:
                    result, seconds = timed(predict, campaign, seeds=args.seeds,
                                            executor=executor)
                    out[f"cluster{n}_s"] = round(seconds, 2)
                    out[f"cluster{n}_identical"] = result == local
                    if n == 2:
                        _, s = timed(executor.map, abs, trivial)
                        out["cluster_ms_per_trivial_task"] = round(1e3 * s / args.trivial, 2)
                finally:
                    executor.client.close()
        ratio = out["cluster2_s"] / local_s  # type: ignore[operator]
        out["ratio_cluster2_to_local"] = round(ratio, 3)
        out["target_met"] = ratio <= 1.10
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
