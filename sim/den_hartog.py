"""Den Hartog's closed-form steady state of the single-DOF oscillator with Coulomb friction.

The reference the tests hold `sim.steady` to (j = d: the force acts on the contact mass). With
m = k = 1 and the non-dimensional units of `sim.model`,

    rho^2 x'' + rho c x' + x + beta sgn(x') = sin(tau),      c = 2 zeta,

Den Hartog (1930 without, 1931 "Forced vibrations with combined Coulomb and viscous friction" with
viscous damping) looked for the motion without standstill, two stops per cycle and symmetric,
x(tau + pi) = -x(tau). Derived here: on the upward half u = tau - theta in [0, pi] the mass slides
with x' > 0, so x = e^{-s u} (a cos(w u) + b sin(w u)) + p1 sin(u) + p2 cos(u) - beta with
s = c / (2 rho), w = sqrt(4 - c^2) / (2 rho) and p1 + i p2 = H e^{i theta}, H = 1 / (1 - rho^2 +
i rho c). The four conditions x(0) = -A, x'(0) = 0, x(pi) = A, x'(pi) = 0 are linear in
(A, a, b, p1, p2); with |p1 + i p2| = |H| they give a quadratic for the one-parameter family of
solutions, whose root with the largest A is the motion. For c = 0 it reduces to Den Hartog's
A = sqrt(V^2 - beta^2 U^2), V = 1 / (1 - rho^2), U = sin(pi / rho) / (rho (1 + cos(pi / rho))),
which `undamped_amplitude` evaluates (the SDOF case of the paper's Eqs. A.4-A.5).

The solution is the motion only while it is consistent: x' > 0 inside the half period (no
further stop) and, at the stop, the spring and the force overcome the static level,
A + sin(theta) > mu beta (else the mass sticks): `continuous`. `continuous_boundary` is the beta
where that ends, the boundary of non-stop motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial.legendre import leggauss
from numpy.typing import NDArray

from sim.model import ModelError

__all__ = ["DenHartog", "continuous_boundary", "den_hartog", "undamped_amplitude"]

_NODES = 100  # Gauss-Legendre nodes on a half period (the free oscillation spans pi / rho rad)
_SAMPLES = 4000  # points on a half period where the velocity is checked for a stop


@dataclass(frozen=True)
class DenHartog:
    """The non-stop steady state: peak displacement `amplitude` A (x k / Q0), `stop` theta (the
    tau of the lower stop, x(theta) = -A; the upper one is theta + pi), first `harmonic` X
    (Eq. 17 convention), and whether it is the actual motion (`continuous`)."""

    amplitude: float
    stop: float
    harmonic: complex
    continuous: bool
    stop_margin: float  # A + sin(theta) - mu beta: > 0 when the mass reverses at the stop
    velocity_margin: float  # min of x' / (u (pi - u)) inside the half period: > 0, no stop


@lru_cache(maxsize=1)
def _gauss() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return leggauss(_NODES)


def _check(rho: float, beta: float, c: float, mu: float) -> None:
    for ok, name, expected, value in (
        (np.isfinite(rho) and rho > 0, "rho", "a finite value > 0", rho),
        (np.isfinite(beta) and beta >= 0, "beta", "a finite value >= 0", beta),
        (np.isfinite(c) and 0 <= c < 2, "c", "a damping coefficient in [0, 2) (underdamped)", c),
        (np.isfinite(mu) and mu >= 1, "mu", "a value >= 1", mu),
    ):
        if not ok:
            raise ModelError(f"{name}: expected {expected}, got {value!r}")


def den_hartog(rho: float, beta: float, c: float = 0.0, mu: float = 1.0) -> DenHartog | None:
    """The symmetric non-stop solution, or None where it has no real amplitude."""
    _check(rho, beta, c, mu)
    s, w = c / (2 * rho), math.sqrt(4 - c * c) / (2 * rho)
    e, cw, sw = math.exp(-s * math.pi), math.cos(w * math.pi), math.sin(w * math.pi)
    h = 1.0 / complex(1 - rho**2, rho * c)
    # unknowns (A, a, b, p1, p2)
    system = np.array([
        [1.0, 1.0, 0.0, 0.0, 1.0],
        [0.0, -s, w, 1.0, 0.0],
        [-1.0, e * cw, e * sw, 0.0, -1.0],
        [0.0, e * (-s * cw - w * sw), e * (w * cw - s * sw), -1.0, 0.0],
    ])
    rhs = np.array([beta, 0.0, beta, 0.0])
    particular = np.linalg.lstsq(system, rhs, rcond=None)[0]
    null = np.linalg.svd(system)[2][-1]
    # |p + t n|^2 = |H|^2 over the (p1, p2) components
    p, nv = particular[3:], null[3:]
    qa, qb, qc = nv @ nv, 2 * p @ nv, p @ p - abs(h) ** 2
    disc = qb * qb - 4 * qa * qc
    if disc < 0:
        return None
    roots = [(-qb + sign * math.sqrt(disc)) / (2 * qa) for sign in (1.0, -1.0)]
    best = max((particular + t * null for t in roots), key=lambda y: y[0])
    amplitude, a, b, p1, p2 = (float(value) for value in best)
    if amplitude <= 0:
        return None
    theta = math.fmod(float(np.angle(complex(p1, p2) / h)) + 2 * math.pi, 2 * math.pi)

    def orbit(u: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        decay = np.exp(-s * u)
        x = decay * (a * np.cos(w * u) + b * np.sin(w * u)) + p1 * np.sin(u) + p2 * np.cos(u)
        v = (decay * ((w * b - s * a) * np.cos(w * u) - (w * a + s * b) * np.sin(w * u))
             + p1 * np.cos(u) - p2 * np.sin(u))
        return x - beta, v

    nodes, weights = _gauss()
    u = 0.5 * math.pi * (nodes + 1)
    integral = 0.5 * math.pi * np.sum(weights * orbit(u)[0] * np.exp(-1j * (u + theta)))
    harmonic = complex(2 * 1j / math.pi * integral)  # both halves contribute alike
    inside = math.pi * np.arange(1, _SAMPLES) / _SAMPLES
    velocity_margin = float(np.min(orbit(inside)[1] / (inside * (math.pi - inside))))
    stop_margin = amplitude + math.sin(theta) - mu * beta
    return DenHartog(amplitude, theta, harmonic, stop_margin > 0 and velocity_margin > 0,
                     stop_margin, velocity_margin)


def undamped_amplitude(rho: float, beta: float) -> float:
    """Den Hartog's closed form for c = 0: A = sqrt(V^2 - beta^2 U^2) (NaN if negative)."""
    _check(rho, beta, 0.0, 1.0)
    v = 1.0 / (1.0 - rho**2)
    u = math.sin(math.pi / rho) / (rho * (1.0 + math.cos(math.pi / rho)))
    square = v * v - (beta * u) ** 2
    return math.sqrt(square) if square >= 0 else math.nan


def continuous_boundary(rho: float, c: float = 0.0, mu: float = 1.0, *,
                        beta_max: float = 1.0) -> float:
    """The friction ratio where non-stop motion ends at `rho` (bisection to 1e-13), taking the
    motion as non-stop below it; NaN if it is non-stop up to `beta_max`."""
    _check(rho, 0.0, c, mu)

    def ok(beta: float) -> bool:
        solution = den_hartog(rho, beta, c, mu)
        return solution is not None and solution.continuous

    if ok(beta_max):
        return math.nan
    lo, hi = 0.0, beta_max
    while hi - lo > 1e-13:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return 0.5 * (lo + hi)
