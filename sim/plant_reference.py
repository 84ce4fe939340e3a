"""An independent integration of a plant's equations: scipy's `solve_ivp` with stick/slip events.

The second method the tests and `benchmarks/plant.py` hold `sim.plant` to. It shares only the
assembled equations (`Assembly.flow`, checked against closed forms elsewhere) and the stick-slip
law; the time stepping (an adaptive Runge-Kutta method instead of exact exponentials) and the
event location (scipy's root finding instead of dyadic bisection) are its own. Slow: tens of
milliseconds per simulated second.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from sim.plant_dynamics import FRICTION0, Assembly

__all__ = ["reference_run"]

Event = Callable[[float, NDArray[np.float64]], float]


def reference_run(assembly: Assembly, levels_n: list[tuple[float, float]], cycle_s: float,
                  drive_v: ArrayLike, ambient_n: ArrayLike | None = None, *,
                  rtol: float = 1e-11, atol: float = 1e-13) -> NDArray[np.float64]:
    """Displacements (m) of every DOF at the end of each cycle, from rest with every contact stuck.

    `levels_n`: (static, kinetic) level of each contact (N); `drive_v`, `ambient_n`: the drive (V,
    after the DAC) and the ambient force (N) held over each cycle.
    """
    a = assembly
    drive = np.asarray(drive_v, dtype=float)
    ambient = np.zeros_like(drive) if ambient_n is None else np.asarray(ambient_n, dtype=float)
    hold = a.holding_rows()
    nc = len(a.contacts)
    sign = [0] * nc
    z = np.zeros(a.n_z)
    flows: dict[tuple[bool, ...], NDArray[np.float64]] = {}
    out = np.empty((drive.size, a.n_dof))
    for k in range(drive.size):
        z[0], z[1] = drive[k], ambient[k]
        t = 0.0
        while t < cycle_s:
            stuck = tuple(s == 0 for s in sign)
            flow = flows.setdefault(stuck, a.flow(stuck))
            events = []
            for i, c in enumerate(a.contacts):
                if sign[i]:
                    events.append(_velocity_event(a.vel(c.dof), sign[i]))
                else:
                    events.append(_breakaway_event(hold[i], levels_n[i][0]))
            sol = solve_ivp(lambda _t, y, f=flow: f @ y, (t, cycle_s), z, method="DOP853",
                            rtol=rtol, atol=atol, events=events)
            z = sol.y[:, -1].copy()
            t = float(sol.t[-1])
            fired = [i for i in range(nc) if sol.t_events[i].size]
            if sol.status == 1 and fired:
                z = sol.y_events[fired[0]][-1].copy()
                _transition(a, hold, levels_n, sign, z, fired[0])
        out[k] = z[a.pos(0):a.pos(0) + a.n_dof]
    return out


def _velocity_event(index: int, sign: int) -> Event:
    """Terminal: the contact's velocity through zero against its sliding direction."""
    def event(_t: float, y: NDArray[np.float64]) -> float:
        return float(y[index])
    event.terminal = True  # type: ignore[attr-defined]
    event.direction = -sign  # type: ignore[attr-defined]
    return event


def _breakaway_event(row: NDArray[np.float64], static_n: float) -> Event:
    """Terminal: the holding force's magnitude up through the static level."""
    def event(_t: float, y: NDArray[np.float64]) -> float:
        return float(abs(row @ y) - static_n)
    event.terminal = True  # type: ignore[attr-defined]
    event.direction = 1  # type: ignore[attr-defined]
    return event


def _transition(a: Assembly, hold: NDArray[np.float64], levels_n: list[tuple[float, float]],
                sign: list[int], z: NDArray[np.float64], i: int) -> None:
    """The stick-slip law at contact i's event (as in `Plant`): if it was sliding, its velocity
    is zero now and it sticks when its holding force is within the static level, else slides the
    other way; if it was stuck, its holding force reached the static level and it slides along."""
    c = a.contacts[i]
    static, kinetic = levels_n[i]
    if sign[i]:
        z[a.vel(c.dof)] = 0.0
        f = float(hold[i] @ z)
        sign[i] = 0 if abs(f) <= static else (1 if f > 0 else -1)
    else:
        sign[i] = 1 if float(hold[i] @ z) > 0 else -1
    z[FRICTION0 + i] = -sign[i] * kinetic
