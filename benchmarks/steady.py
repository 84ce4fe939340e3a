"""Benchmark of `sim.steady` on the 2-DOF model of Fig. 3 (`configs/paper/fig2.yaml`).

    python benchmarks/steady.py [--reference-points 8] [--grid 200] [--sweep-rho 1000]
                                [--workers 2] [--repeat 3]

Prints one JSON object, everything measured in the same run:
- `reference`: on `--reference-points` (rho, beta) points in every regime, `steady_state` from
  rest against what a user would otherwise write, `sim.marching` (solve_ivp DOP853 with
  stick/slip events from rest until the first harmonic changes by < 1e-6 per period): ms per
  point (median, p90) of both, `speedup` (ratio of the medians), `agreement` (max relative
  difference of |X| over the DOFs and points) and the exact solver's own `max_residual`.
  Targets (issue 2): speedup >= 100 at equal or better accuracy (the exact solver is checked to
  ~1e-10 against closed forms in the tests; the reference's error is its difference from it).
- `grid`: `steady_state` from rest on a refined rho grid of `--grid` points x beta 0.25 0.5 1 2
  4 (best of `--repeat` per point): median and p90 ms per point. Target: median <= 2 ms.
- `sweep`: `sweep` over a refined grid of `--sweep-rho` points x the same 5 betas with
  `--workers` processes (one start from rest per piece, then continuation): wall time (s) and
  the fraction converged. Target: <= 10 s on 2 cores.
`load_1min` is the load average before the run: the box is shared, rerun if it is high. Every
time is also given as CPU time (`median_cpu_ms`, `speedup_cpu`; for the sweep the workers' CPU
seconds and that over `--workers`, the wall time on idle cores), which other load inflates less.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np

from sim.marching import march
from sim.model import Chain
from sim.model_config import load_model_file
from sim.steady import steady_state
from sim.sweep import rho_grid, sweep

T = TypeVar("T")
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper" / "fig2.yaml"
BETAS = [0.25, 0.5, 1.0, 2.0, 4.0]
#: stick-slip at low rho and near breakaway, continuous at and between the resonances, stuck
REFERENCE_POINTS = [(0.1, 0.25), (0.5, 1.0), (0.74, 0.25), (0.9, 4.0), (1.2, 0.5), (1.5, 0.25),
                    (0.3, 0.5), (1.05, 2.0), (2.4, 0.25), (0.6, 2.0)]


def _stats(times: list[tuple[float, float]]) -> dict[str, float]:
    """Median, p90 and max of the wall times, and the median CPU time, in ms."""
    wall, cpu = (1e3 * np.asarray(t) for t in zip(*times, strict=True))
    return {"median_ms": float(np.median(wall)), "p90_ms": float(np.percentile(wall, 90)),
            "max_ms": float(wall.max()), "median_cpu_ms": float(np.median(cpu))}


def _timed(function: Callable[..., T], *args: object, repeat: int = 1
           ) -> tuple[tuple[float, float], T]:
    """(wall, CPU) time of the fastest of `repeat` calls, and the last result. The CPU time
    of this process is what the box's other load does not inflate much."""
    best = (np.inf, np.inf)
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        result = function(*args)
        best = min(best, (time.perf_counter() - t0, time.process_time() - c0))
    return best, result


def reference(chain: Chain, points: list[tuple[float, float]], repeat: int) -> dict:
    exact_s, reference_s, differences, residuals, regimes = [], [], [], [], []
    for rho, beta in points:
        t_exact, state = _timed(steady_state, chain, rho, beta, repeat=repeat)
        t_ref, marched = _timed(march, chain, rho, beta)
        exact_s.append(t_exact)
        reference_s.append(t_ref)
        size = np.abs(state.harmonic)
        differences.append(float(np.max(np.abs(np.abs(marched.harmonic) - size) / size.max())))
        residuals.append(state.residual)
        regimes.append(state.regime)
    exact, ref = _stats(exact_s), _stats(reference_s)
    return {"points": [list(p) for p in points], "regimes": regimes,
            "steady_state": exact, "solve_ivp": ref,
            "speedup": ref["median_ms"] / exact["median_ms"],
            "speedup_cpu": ref["median_cpu_ms"] / exact["median_cpu_ms"],
            "agreement": max(differences), "max_residual": max(residuals)}


def grid(chain: Chain, n: int, repeat: int) -> dict:
    rho = rho_grid(chain, 0.02, 3.0, n)
    seconds, converged = [], 0
    for beta in BETAS:
        for r in rho:
            t, state = _timed(steady_state, chain, float(r), beta, repeat=repeat)
            seconds.append(t)
            converged += state.converged
    return {"points": len(seconds), "converged": converged / len(seconds), **_stats(seconds)}


def sweep_time(chain: Chain, n: int, workers: int) -> dict:
    rho = rho_grid(chain, 0.02, 3.0, n)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    result = sweep(chain, rho, BETAS, workers=workers)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return {"rho": n, "beta": BETAS, "workers": workers, "wall_s": wall,
            "workers_cpu_s": cpu, "wall_on_idle_cores_s": cpu / workers,
            "converged": float(result.converged.mean()),
            "max_residual": float(result.residual.max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference-points", type=int, default=8)
    parser.add_argument("--grid", type=int, default=200)
    parser.add_argument("--sweep-rho", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    chain = load_model_file(CONFIG).safe
    out = {"model": "configs/paper/fig2.yaml", "load_1min": os.getloadavg()[0],
           "reference": reference(chain, REFERENCE_POINTS[:args.reference_points], args.repeat),
           "grid": grid(chain, args.grid, args.repeat),
           "sweep": sweep_time(chain, args.sweep_rho, args.workers)}
    out["targets"] = {
        "grid_median_ms<=2": out["grid"]["median_ms"] <= 2.0,
        "sweep_wall_s<=10": out["sweep"]["wall_s"] <= 10.0,
        "speedup>=100": out["reference"]["speedup"] >= 100.0,
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
