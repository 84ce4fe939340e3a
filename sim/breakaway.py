"""Where a smooth positive function of the frequency ratio rho crosses a level.

The numerical part of the breakaway frequencies (`sim.linear.breakaway_frequencies`): the magnitude
of the holding force |H(rho)| is a ratio of polynomials in i rho whose peaks and dips sit at the
complex roots s = sigma + i omega of its denominator and numerator, with a width |sigma|. A grid
that is dense within a few hundred widths of every omega, then refined at each local extremum by
a bounded 1-D optimization, brackets every crossing of a level (also one that only grazes a peak
or a dip), which brentq then locates to machine precision.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq, minimize_scalar

__all__ = ["Magnitude", "feature_grid", "level_crossings", "refine_extrema"]

Magnitude = Callable[[NDArray[np.float64]], NDArray[np.float64]]

_POINTS_PER_FEATURE = 200  # even, so that the centre of an undamped feature is never sampled
_FEATURE_SPAN = 1e3  # half-widths either side of a feature
_LOW, _HIGH = 1e-6, 16.0  # the base grid spans [_LOW, _HIGH] x scale
_TAIL_LIMIT = 1e12  # rho beyond which no crossing is searched


def feature_grid(features: NDArray[np.complex128], scale: float) -> NDArray[np.float64]:
    """Ascending rho > 0: a base grid over [1e-6, 16] x `scale`, dense around every feature.

    `features`: complex roots s = sigma + i omega; around rho = |omega| the points are spaced by
    about 0.08 |sigma| and spread out to 1000 |sigma| (a floor of 1e-9 |omega| on |sigma|).
    """
    base = np.concatenate([np.geomspace(_LOW * scale, _HIGH * scale, 3000),
                           np.linspace(0.0, _HIGH * scale, 4001)[1:]])
    t = np.sinh(np.linspace(-np.arcsinh(_FEATURE_SPAN), np.arcsinh(_FEATURE_SPAN),
                            _POINTS_PER_FEATURE))
    upper = features[features.imag > 0]  # a conjugate pair is one feature
    widths = np.maximum(np.abs(upper.real), 1e-9 * upper.imag)
    dense = (upper.imag[:, None] + widths[:, None] * t[None, :]).ravel()
    grid = np.sort(np.concatenate([base, dense[dense > 0]]))
    distinct = np.concatenate([[True], np.diff(grid) > 1e-12 * grid[1:]])
    return grid[distinct]


def refine_extrema(magnitude: Magnitude, grid: NDArray[np.float64],
                   values: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Add the exact location of every strict interior local extremum of `values` to the grid."""
    inner = values[1:-1]
    peaks = (inner > values[:-2]) & (inner > values[2:])
    dips = (inner < values[:-2]) & (inner < values[2:])
    found = []
    for i in np.flatnonzero(peaks | dips) + 1:
        sign = -1.0 if peaks[i - 1] else 1.0
        result = minimize_scalar(lambda r, s=sign: s * magnitude(np.array([r]))[0],
                                 bounds=(grid[i - 1], grid[i + 1]), method="bounded",
                                 options={"xatol": 1e-14 * grid[i]})
        found.append(float(result.x))
    if not found:
        return grid, values
    extra = np.array(found)
    all_rho = np.concatenate([grid, extra])
    all_values = np.concatenate([values, magnitude(extra)])
    order = np.argsort(all_rho, kind="stable")
    return all_rho[order], all_values[order]


def level_crossings(magnitude: Magnitude, grid: NDArray[np.float64],
                    values: NDArray[np.float64], level: float) -> NDArray[np.float64]:
    """All rho in (0, 1e12) where `magnitude` equals `level` (> 0), ascending.

    `values` = `magnitude(grid)` on a grid that resolves its extrema (`refine_extrema`). Beyond the
    grid the function is taken as monotone: the grid is extended geometrically until it drops
    below `level` (a decaying tail) or 1e12 is reached.
    """
    while values[-1] > level and grid[-1] < _TAIL_LIMIT:
        tail = grid[-1] * np.geomspace(1.0, 2.0, 9)[1:]
        grid, values = np.concatenate([grid, tail]), np.concatenate([values, magnitude(tail)])
    excess = values - level
    roots = list(grid[excess == 0.0])

    def f(r: float) -> float:
        return float(magnitude(np.array([r]))[0]) - level

    for i in np.flatnonzero(excess[:-1] * excess[1:] < 0):
        roots.append(brentq(f, grid[i], grid[i + 1], xtol=1e-15 * grid[i], rtol=1e-15))
    return np.unique(np.array(roots, dtype=float))
