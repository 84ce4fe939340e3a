"""Steady states over a grid of frequency ratios rho for a list of friction ratios beta (Fig. 3).

`sweep` solves every (beta, rho) with `sim.steady.steady_state` on worker processes, together
with the frictionless and fully-stuck FRFs (`sim.linear`). With `start="continuation"` the rho
grid is traversed in the given order and each point starts from the previous one; with
`start="rest"` every point starts from rest. For mu = 1 the steady state is unique and the grid is
split into independent pieces for the workers (each piece starts from rest, then continues); for
mu > 1, where the branch followed matters, each beta is one task, so the result never depends on
`workers`. The pieces run on local processes or on a cluster (`sim.schema.executor`), in the
same order. A point that does not converge is not continued from. `rho_grid` builds a grid that
is dense around the resonances and anti-resonances of the frictionless and fully-stuck systems.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim.linear import checked_grid, frf, modes, stuck_frf
from sim.model import Chain, ModelError
from sim.schema.executor import Executor, LocalExecutor
from sim.steady import SteadyState, steady_state

__all__ = ["Sweep", "rho_grid", "sweep"]

_STARTS = ("continuation", "rest")
_TASKS_PER_WORKER = 4


@dataclass(frozen=True)
class Sweep:
    """Steady states on rho x beta; per-point arrays are indexed [beta, rho].

    `harmonic` (len(beta), len(rho), n): first harmonics (NaN where not converged); `regime`,
    `stuck_fraction`, `residual`, `converged`, `stops_per_cycle` as in `SteadyState`;
    `frictionless` (len(rho), n) the FRF without contact; `fully_stuck` (len(rho), n) the FRF
    with m_j held (its DOF 0), None without contact or when the contact is on the driven mass.
    """

    rho: NDArray[np.float64]
    beta: NDArray[np.float64]
    harmonic: NDArray[np.complex128]
    regime: NDArray[np.str_]
    stuck_fraction: NDArray[np.float64]
    residual: NDArray[np.float64]
    converged: NDArray[np.bool_]
    frictionless: NDArray[np.complex128]
    fully_stuck: NDArray[np.complex128] | None
    stops_per_cycle: NDArray[np.int_]


def _solve_piece(chain: Chain, rho: NDArray[np.float64], beta: float, start: str
                 ) -> list[SteadyState]:
    """One task: the points of one beta over a piece of the rho grid (continuing from the last
    converged point)."""
    out: list[SteadyState] = []
    guess = None
    for r in rho:
        state = steady_state(chain, float(r), beta, guess=guess)
        out.append(state)
        if start == "continuation" and state.converged:
            guess = state
    return out


def sweep(chain: Chain, rho: ArrayLike, beta: ArrayLike, *, start: str = "continuation",
          workers: int = 2, executor: Executor | None = None) -> Sweep:
    """Steady states at every (beta, rho), on `workers` processes (1: in this process) or on
    `executor`. `workers` also sets how the grid is split, so a cluster's result is that of
    `workers` local processes, whatever its number of workers."""
    rho_values = checked_grid(rho, "rho", 0.0, strict=True)
    beta_values = checked_grid(beta, "beta", 0.0, strict=False)
    if start not in _STARTS:
        raise ModelError(f"start: expected one of {', '.join(_STARTS)}, got {start!r}")
    if not (int(workers) == workers and workers >= 1):
        raise ModelError(f"workers: expected an integer >= 1, got {workers!r}")
    # at least 4 tasks per worker, so that betas of unequal cost still share the workers evenly
    pieces = 1 if (chain.mu > 1.0 and start == "continuation") or workers == 1 else \
        max(1, math.ceil(_TASKS_PER_WORKER * workers / beta_values.size))
    bounds = np.linspace(0, rho_values.size, min(pieces, rho_values.size) + 1).astype(int)
    tasks = [(float(b), lo, hi) for b in beta_values for lo, hi in itertools.pairwise(bounds)]
    results = (executor or LocalExecutor(int(workers))).map(
        _solve_piece, [(chain, rho_values[lo:hi], b, start) for b, lo, hi in tasks])
    states = [s for piece in results for s in piece]
    shape = (beta_values.size, rho_values.size)
    fully_stuck = None
    if chain.contact is not None and chain.contact != chain.driven:
        fully_stuck = stuck_frf(chain, rho_values)
    return Sweep(
        rho=rho_values, beta=beta_values,
        harmonic=np.array([s.harmonic for s in states]).reshape(*shape, chain.n),
        regime=np.array([s.regime for s in states]).reshape(shape),
        stuck_fraction=np.array([s.stuck_fraction for s in states]).reshape(shape),
        residual=np.array([s.residual for s in states]).reshape(shape),
        converged=np.array([s.converged for s in states]).reshape(shape),
        frictionless=frf(chain, rho_values), fully_stuck=fully_stuck,
        stops_per_cycle=np.array([s.stops_per_cycle for s in states]).reshape(shape))


def _features(chain: Chain) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centres and half-power half-widths (zeta * omega) of the resonances of the frictionless
    and fully-stuck systems and of the driven point's anti-resonances (the chain with DOF d
    held)."""
    systems = [chain]
    if chain.contact is not None and chain.contact != chain.driven:
        systems.append(chain.stuck())
    keep = np.array([i for i in range(chain.n) if i != chain.driven], dtype=int)
    if keep.size:
        sub = np.ix_(keep, keep)
        systems.append(Chain(chain.mass[sub].copy(), chain.stiffness[sub].copy(),
                             chain.damping[sub].copy(), driven=0))
    centres, widths = [], []
    for system in systems:
        m = modes(system)
        centres.append(m.frequencies)
        widths.append(m.damping_ratios * m.frequencies)
    return np.concatenate(centres), np.concatenate(widths)


def rho_grid(chain: Chain, start: float, stop: float, n: int, *, refine: bool = True
             ) -> NDArray[np.float64]:
    """`n` ascending frequency ratios from `start` to `stop` (both included).

    Uniform, or with `refine` half of the points spread uniformly and half shared among the
    features of `_features` inside the range, as Lorentzians of their half-widths (floored at
    1e-4 of the range): half of a feature's share falls within its half-power band.
    """
    if not (np.isfinite(start) and np.isfinite(stop) and 0 < start < stop):
        raise ModelError(f"start, stop: expected finite 0 < start < stop, got {start!r}, {stop!r}")
    if not (int(n) == n and n >= 2):
        raise ModelError(f"n: expected an integer >= 2 grid points, got {n!r}")
    n = int(n)
    if not refine:
        return np.linspace(start, stop, n)
    centres, widths = _features(chain)
    span = stop - start
    widths = np.maximum(widths, 1e-4 * span)
    inside = (centres > start - 3 * widths) & (centres < stop + 3 * widths) & (centres > 0)
    centres, widths = centres[inside], widths[inside]
    if centres.size == 0:
        return np.linspace(start, stop, n)

    weights = span / (centres.size * np.pi)  # each feature: span / F, all together: span

    def cumulative(r: NDArray[np.float64]) -> NDArray[np.float64]:
        return (r - start) + weights * ((np.arctan((r[:, None] - centres) / widths)
                                         - np.arctan((start - centres) / widths)).sum(axis=1))

    total = float(cumulative(np.array([stop]))[0])
    target = np.linspace(0.0, total, n)
    lo, hi = np.full(n, start), np.full(n, stop)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        below = cumulative(mid) < target
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    grid = 0.5 * (lo + hi)
    grid[0], grid[-1] = start, stop
    return grid
