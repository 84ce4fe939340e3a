"""The damage error function of the paper's Eq. (27) and its normalized form (Sec. 4).

    eps = 1 / (rho_f - rho_i) * integral_{rho_i}^{rho_f} |X_S(rho) - X_D(rho)| d rho        (Eq. 27)

X_S and X_D are the driven-point transmissibilities of the safe and the damaged system on a common
grid of frequency ratios rho, in the paper's units x k / Q0. The normalized error divides eps by the
error of a reference pair, in the paper the frictionless systems (Sec. 4, after Eq. 27).

What |X_S - X_D| means is the option `difference`:

- ``"complex"`` (default): the modulus of the difference of the complex transmissibilities, in units
  of x k / Q0. This is the literal reading: Eq. (17) defines X as the (complex) first Fourier
  harmonic and Eq. (27) takes the modulus of the difference; the paper converts eps itself to dB
  afterwards ("the absolute error eps expressed in decibels", Sec. 4.1.1, Fig. 7b), so the integrand
  is linear, not a difference of dB values.
- ``"magnitude"``: ||X_S| - |X_D||, the difference of magnitudes, in x k / Q0. It ignores phase and
  is never larger than the complex one (reverse triangle inequality).
- ``"db"``: |20 log10 |X_S| - 20 log10 |X_D||, the difference of the dB magnitudes of the figures,
  in dB. It weighs anti-resonances as much as resonances.

The integral is the trapezoidal rule on the given points; band edges between points are linearly
interpolated. `where` leaves points out (non-converged steady states): the integrand is then
interpolated linearly across them, and the band width stays rho_f - rho_i.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["DIFFERENCES", "ErrorInputError", "error", "normalized_error"]

Difference = Literal["complex", "magnitude", "db"]
DIFFERENCES: tuple[str, ...] = ("complex", "magnitude", "db")


class ErrorInputError(ValueError):
    """Bad input to an error function; the message names the argument."""


def error(safe: ArrayLike, damaged: ArrayLike, rho: ArrayLike, *,
          band: tuple[float, float] | None = None, difference: Difference = "complex",
          where: ArrayLike | None = None) -> float | NDArray[np.float64]:
    """The error of Eq. (27) between transmissibilities `safe` and `damaged` sampled at `rho`.

    `safe` and `damaged` broadcast together, their last axis along `rho` (strictly increasing);
    `band` = (rho_i, rho_f) within the grid, default the whole grid; `where` (broadcastable, bool)
    selects the points used. Returns a float for 1-D input, else an array over the leading axes.
    Units: those of X (x k / Q0) for "complex" and "magnitude", dB for "db".
    """
    return _band_mean(safe, damaged, rho, band, difference, where)


def normalized_error(safe: ArrayLike, damaged: ArrayLike, safe_reference: ArrayLike,
                     damaged_reference: ArrayLike, rho: ArrayLike, *,
                     band: tuple[float, float] | None = None, difference: Difference = "complex",
                     where: ArrayLike | None = None) -> float | NDArray[np.float64]:
    """Eq. (27) of (`safe`, `damaged`) divided by Eq. (27) of the reference pair (dimensionless).

    The paper's reference is the frictionless safe and damaged pair, so its normalized error is 1.
    The reference pair uses every point (`where` applies to `safe`/`damaged` only).
    """
    reference = np.asarray(_band_mean(safe_reference, damaged_reference, rho, band, difference,
                                      None))
    if np.any(reference <= 0):
        raise ErrorInputError(f"reference: expected a nonzero reference error, got "
                              f"{reference.tolist()}")
    return _band_mean(safe, damaged, rho, band, difference, where) / reference


def _band_mean(safe: ArrayLike, damaged: ArrayLike, rho: ArrayLike,
               band: tuple[float, float] | None, difference: str,
               where: ArrayLike | None) -> float | NDArray[np.float64]:
    """Mean of the chosen |X_S - X_D| over the band, per leading index."""
    grid = _grid(rho)
    gap = _difference(np.asarray(safe), np.asarray(damaged), difference)
    if gap.shape[-1] != grid.size:
        raise ErrorInputError(f"safe/damaged: expected {grid.size} points along the last axis "
                              f"(one per rho), got {gap.shape[-1]}")
    lo, hi = _band(grid, band)
    try:
        used = np.broadcast_to(np.ones((), bool) if where is None else np.asarray(where, bool),
                               gap.shape)
    except ValueError:
        raise ErrorInputError(f"where: expected a shape that broadcasts to {gap.shape}, got "
                              f"{np.shape(where)}") from None
    bad = used & ~np.isfinite(gap)
    if np.any(bad):
        raise ErrorInputError(f"safe/damaged: expected finite values (and nonzero magnitudes for "
                              f"difference='db') at the used points, got non-finite "
                              f"|X_S - X_D| at indices {np.argwhere(bad).tolist()}")
    rows = [_mean_over(grid[u], g[u], lo, hi)
            for g, u in zip(gap.reshape(-1, grid.size), used.reshape(-1, grid.size), strict=True)]
    out = np.asarray(rows).reshape(gap.shape[:-1])
    return float(out) if out.ndim == 0 else out


def _grid(rho: ArrayLike) -> NDArray[np.float64]:
    grid = np.asarray(rho, dtype=float)
    if grid.ndim != 1 or grid.size < 2:
        raise ErrorInputError(f"rho: expected a 1-D grid of at least 2 points, got shape "
                              f"{grid.shape}")
    if not np.all(np.isfinite(grid)) or np.any(np.diff(grid) <= 0):
        raise ErrorInputError(f"rho: expected finite, strictly increasing values, got "
                              f"{grid.tolist()}")
    return grid


def _difference(safe: NDArray, damaged: NDArray, difference: str) -> NDArray[np.float64]:
    """The integrand |X_S - X_D| in the chosen reading (see the module docstring)."""
    try:
        safe, damaged = np.broadcast_arrays(safe, damaged)
    except ValueError:
        raise ErrorInputError(f"safe/damaged: expected shapes that broadcast, got {safe.shape} "
                              f"and {damaged.shape}") from None
    with np.errstate(divide="ignore", invalid="ignore"):
        if difference == "complex":
            return np.abs(safe - damaged)
        if difference == "magnitude":
            return np.abs(np.abs(safe) - np.abs(damaged))
        if difference == "db":
            return np.abs(20.0 * (np.log10(np.abs(safe)) - np.log10(np.abs(damaged))))
    raise ErrorInputError(f"difference: expected one of {list(DIFFERENCES)}, got {difference!r}")


def _band(grid: NDArray[np.float64], band: tuple[float, float] | None) -> tuple[float, float]:
    if band is None:
        return float(grid[0]), float(grid[-1])
    lo, hi = (float(b) for b in band)
    if not grid[0] <= lo < hi <= grid[-1]:
        raise ErrorInputError(f"band: expected rho_i < rho_f within the grid "
                              f"[{grid[0]:g}, {grid[-1]:g}], got ({lo:g}, {hi:g})")
    return lo, hi


def _mean_over(x: NDArray[np.float64], y: NDArray[np.float64], lo: float, hi: float) -> float:
    """Trapezoidal mean of y(x) over [lo, hi], linear interpolation at the edges."""
    if np.count_nonzero((x >= lo) & (x <= hi)) < 2:
        raise ErrorInputError(f"band/where: expected at least 2 used points within the band "
                              f"[{lo:g}, {hi:g}], got {np.count_nonzero((x >= lo) & (x <= hi))}")
    inside = (x > lo) & (x < hi)
    xs = np.concatenate(([lo], x[inside], [hi]))
    return float(np.trapezoid(np.interp(xs, x, y), xs) / (hi - lo))
