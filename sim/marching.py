"""An independent reference for `sim.steady`: time marching from rest with `solve_ivp` and events.

What a user would otherwise write: Eq. (3) integrated by `scipy.integrate.solve_ivp` (DOP853) from
rest at tau = 0, switching between the sliding equations and the stuck equations at the events
(x_j' = 0 while sliding, |holding force| = mu beta while stuck), period after period, until the
first harmonic changes by less than `tol` (relative, max over the DOFs) from one period to the
next. The first harmonic is integrated with the motion, as extra states I' = x e^{-i tau}, so it
carries the integrator's accuracy. It shares no code with `sim.piecewise`/`sim.steady`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from sim.model import Chain, ModelError

__all__ = ["MarchResult", "march"]


@dataclass(frozen=True)
class MarchResult:
    """`harmonic` (n,) of the last period (Eq. 17 convention, as `SteadyState.harmonic`),
    `change`: its relative change over the last period, `periods` integrated, `converged`
    (change < tol), `stuck_fraction` of the last period and its number of stick phases."""

    harmonic: NDArray[np.complex128]
    change: float
    periods: int
    converged: bool
    stuck_fraction: float
    stick_phases: int


class _Equations:
    """Right-hand sides and holding force of Eq. (3), state (x, x', Re I, Im I)."""

    def __init__(self, chain: Chain, rho: float, beta: float) -> None:
        assert chain.contact is not None
        self.n, self.j, self.d = chain.n, chain.contact, chain.driven
        self.rho, self.beta = rho, beta
        self.m, self.k, self.c = chain.mass, chain.stiffness, chain.damping
        self.free = np.array([i for i in range(chain.n) if i != chain.contact], dtype=int)
        self.level = chain.mu * beta

    def _load(self, tau: float, x: NDArray[np.float64], v: NDArray[np.float64]
              ) -> NDArray[np.float64]:
        load = -self.k @ x - self.rho * (self.c @ v)
        load[self.d] += math.sin(tau)
        return load

    def sliding(self, s: int) -> Callable[[float, NDArray[np.float64]], NDArray[np.float64]]:
        def rhs(tau: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
            n = self.n
            x, v = y[:n], y[n:2 * n]
            load = self._load(tau, x, v)
            load[self.j] -= self.beta * s
            a = np.linalg.solve(self.rho**2 * self.m, load)
            return np.concatenate([v, a, x * math.cos(tau), -x * math.sin(tau)])
        return rhs

    def _stuck_acceleration(self, tau: float, y: NDArray[np.float64]
                            ) -> tuple[NDArray[np.float64], float]:
        n, f, j = self.n, self.free, self.j
        x, v = y[:n], y[n:2 * n].copy()
        v[j] = 0.0
        load = self._load(tau, x, v)
        a = np.zeros(n)
        if f.size:
            a[f] = np.linalg.solve(self.rho**2 * self.m[np.ix_(f, f)], load[f])
        hold = load[j] - self.rho**2 * (self.m[j] @ a)
        return a, float(hold)

    def stuck(self, tau: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        n = self.n
        x, v = y[:n], y[n:2 * n].copy()
        v[self.j] = 0.0
        a, _ = self._stuck_acceleration(tau, y)
        return np.concatenate([v, a, x * math.cos(tau), -x * math.sin(tau)])

    def hold(self, tau: float, y: NDArray[np.float64]) -> float:
        return self._stuck_acceleration(tau, y)[1]


def march(chain: Chain, rho: float, beta: float, *, tol: float = 1e-6, max_periods: int = 20000,
          rtol: float = 1e-10, atol: float = 1e-12,
          start: tuple[float, NDArray[np.float64]] | None = None) -> MarchResult:
    """Integrate from rest (or from the state z = (x, x') at tau, `start` = (tau, z)) until the
    first harmonic over a period changes by less than `tol` from one period to the next."""
    if chain.contact is None:
        raise ModelError("contact: expected a contact DOF for the marching reference, got None")
    if not (np.isfinite(rho) and rho > 0):
        raise ModelError(f"rho: expected a finite frequency ratio > 0, got {rho!r}")
    if not (np.isfinite(beta) and beta > 0):
        raise ModelError(f"beta: expected a finite friction ratio > 0, got {beta!r}")
    eq = _Equations(chain, rho, beta)
    n, j = chain.n, chain.contact
    fastest = math.sqrt(max(np.linalg.eigvals(np.linalg.solve(chain.mass, chain.stiffness)).real))
    max_step = min(2 * math.pi / 64, 0.2 * rho / max(fastest, 1e-12))

    def stop(tau: float, y: NDArray[np.float64]) -> float:
        return y[n + j]

    def upper(tau: float, y: NDArray[np.float64]) -> float:
        return eq.hold(tau, y) - eq.level

    def lower(tau: float, y: NDArray[np.float64]) -> float:
        return eq.hold(tau, y) + eq.level

    stop.terminal = upper.terminal = lower.terminal = True  # type: ignore[attr-defined]
    upper.direction, lower.direction = 1.0, -1.0  # type: ignore[attr-defined]

    y = np.zeros(4 * n)
    origin = 0.0
    mode = 0  # from rest, m_j sticks until the holding force reaches mu beta
    if start is not None:
        origin, y[:2 * n] = float(start[0]), start[1]
        velocity = y[n + j]
        hold = eq.hold(origin, y)
        mode = (int(np.sign(velocity)) if velocity != 0.0
                else 0 if abs(hold) <= eq.level else int(np.sign(hold)))
    previous = None
    change = math.inf
    harmonic = np.zeros(n, dtype=complex)
    stuck_time, sticks = 0.0, 0
    for period in range(1, max_periods + 1):
        tau, end = origin + 2 * math.pi * (period - 1), origin + 2 * math.pi * period
        y[2 * n:] = 0.0
        stuck_time, sticks = 0.0, 0
        while tau < end:
            if mode == 0:
                events = [upper, lower]
                sol = solve_ivp(eq.stuck, (tau, end), y, method="DOP853", events=events,
                                rtol=rtol, atol=atol, max_step=max_step)
            else:
                stop.direction = -float(mode)  # type: ignore[attr-defined]
                sol = solve_ivp(eq.sliding(mode), (tau, end), y, method="DOP853",
                                events=[stop], rtol=rtol, atol=atol, max_step=max_step)
            t_new, y = float(sol.t[-1]), sol.y[:, -1].copy()
            if mode == 0:
                stuck_time += t_new - tau
                sticks += 1
            tau = t_new
            if sol.status != 1:  # reached the period end
                break
            if mode == 0:
                mode = 1 if eq.hold(tau, y) > 0 else -1
            else:
                y[n + j] = 0.0
                hold = eq.hold(tau, y)
                mode = 0 if abs(hold) <= eq.level else (1 if hold > 0 else -1)
        harmonic = 1j / math.pi * (y[2 * n:3 * n] + 1j * y[3 * n:])
        if previous is not None:
            change = float(np.abs(harmonic - previous).max() / max(np.abs(harmonic).max(), 1e-300))
            if change < tol:
                return MarchResult(harmonic, change, period, True, stuck_time / (2 * math.pi),
                                   sticks)
        previous = harmonic
    return MarchResult(harmonic, change, max_periods, False, stuck_time / (2 * math.pi), sticks)
