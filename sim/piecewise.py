"""Exact integration of the paper's chain over a period: the sequence of stick and slip phases.

`propagate` runs the phases of `sim.phases` one after the other, each until its event
(`sim.events`): a stop (x_j' = 0 while sliding; m_j then sticks if its holding force is within
mu beta, else it slides on in the direction of that force) and a breakaway (|holding force| =
mu beta while stuck). `Period` keeps the phases, samples the orbit and integrates its first
harmonic in closed form.

The monodromy matrix (`propagate(..., jacobian=True)`) is the product of the phase transition
matrices V exp(L dtau) V^-1 and the saltation matrices at the events,
S = I + (f+ - f-) grad(g)^T / (grad(g) . f- + dg/dtau) for an event g(z, tau) = 0 between the
vector fields f- and f+.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim.events import breakaway, slip_stop
from sim.phases import TWO_PI, PhaseSystems

__all__ = ["EventLimitError", "Period", "Phase", "initial_mode", "propagate"]

_MAX_EVENTS = 10000  # events in one call of `propagate` before it gives up (chattering)


class EventLimitError(ValueError):
    """More than 10000 stick/slip events in one period at this (rho, beta)."""


@dataclass(frozen=True)
class Phase:
    """One stick (mode 0) or slip (mode = sgn(x_j') = +-1) interval [start, end] of tau."""

    mode: int
    start: float
    end: float
    q: NDArray[np.complex128]  # modal coordinates at `start`
    p: float  # the phase's constant load: beta * mode while sliding, x_j* while stuck


@dataclass(frozen=True)
class Period:
    """The motion from `start` to `end` (a period, or half of one): its phases, the end state
    and the monodromy matrix d z(end) / d z(start)."""

    start: float
    end: float
    phases: tuple[Phase, ...]
    end_state: NDArray[np.float64]
    monodromy: NDArray[np.float64] | None

    def completed(self) -> Period:
        """The full period from a half period of a symmetric orbit, z(tau + pi) = -z(tau): the
        second half mirrors the first (each phase with opposite mode, modal coordinates and
        load). Eq. (3) is invariant under x(tau) -> -x(tau + pi), since sgn is odd."""
        mirrored = [Phase(-ph.mode, ph.start + math.pi, ph.end + math.pi, -ph.q, -ph.p)
                    for ph in self.phases]
        phases = list(self.phases)
        if phases[-1].mode != 0 and phases[-1].mode == mirrored[0].mode:  # across the half mark
            last = phases.pop()
            mirrored[0] = Phase(last.mode, last.start, mirrored[0].end, last.q, last.p)
        return Period(self.start, self.start + TWO_PI, (*phases, *mirrored), -self.end_state,
                      None)

    def stops(self) -> int:
        """Velocity zeros of m_j: slip phases that end in an event (not at the period end)."""
        return sum(1 for ph in self.phases if ph.mode != 0 and ph.end < self.end)

    def stuck_time(self) -> float:
        """Total duration (in tau) of the stick phases."""
        return sum(ph.end - ph.start for ph in self.phases if ph.mode == 0)

    def stick_phases(self, minimum: float = 0.0) -> int:
        """Stick intervals longer than `minimum`, counting one that wraps the period end once."""
        count = sum(1 for ph in self.phases if ph.mode == 0 and ph.end - ph.start > minimum)
        first, last = self.phases[0], self.phases[-1]
        if len(self.phases) > 1 and first.mode == 0 and last.mode == 0:
            count -= 1
        return max(count, 0)

    def sample(self, systems: PhaseSystems, tau: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """x and x' at the times `tau` (taken modulo 2 pi onto this period), each (len(tau), n)."""
        n = systems.n
        local = self.start + np.mod(np.asarray(tau, dtype=float) - self.start, TWO_PI)
        out = np.zeros((local.size, 2 * n))
        starts = np.array([ph.start for ph in self.phases])
        which = np.clip(np.searchsorted(starts, local, side="right") - 1, 0, len(starts) - 1)
        for index, ph in enumerate(self.phases):
            t = local[which == index]
            if t.size == 0:
                continue
            system = systems.slip if ph.mode else systems.stick
            e = np.exp(np.outer(t - ph.start, system.eigenvalues))
            z = ((e * ph.q) @ system.vectors.T).real + np.imag(
                np.exp(1j * t)[:, None] * system.harmonic) + ph.p * system.static
            if ph.mode:
                out[which == index] = z
            else:
                rows = np.flatnonzero(which == index)
                out[np.ix_(rows, systems.free_state)] = z
                out[rows, systems.j] = ph.p
        return out[:, :n], out[:, n:]

    def harmonic(self, systems: PhaseSystems) -> NDArray[np.complex128]:
        """First harmonic X = (i / pi) integral x(tau) e^{-i tau} dtau over the period (Eq. 17),
        integrated in closed form phase by phase."""
        n = systems.n
        total = np.zeros(n, dtype=complex)
        for ph in self.phases:
            system = systems.slip if ph.mode else systems.stick
            m = system.eigenvalues.size // 2
            a, b = ph.start, ph.end
            ea, eb = np.exp(-1j * a), np.exp(-1j * b)
            shifted = system.eigenvalues - 1j
            modal = system.vectors[:m] @ (ph.q * ea * np.expm1(shifted * (b - a)) / shifted)
            amplitude = system.harmonic[:m]
            forced = (amplitude * (b - a)
                      - np.conj(amplitude) * (eb**2 - ea**2) / (-2j)) / (2j)
            constant = 1j * (eb - ea) * ph.p * system.static[:m]
            part = modal + forced + constant
            if ph.mode:
                total += part
            else:
                total[systems.free] += part
                total[systems.j] += 1j * (eb - ea) * ph.p
        return 1j / math.pi * total


def initial_mode(systems: PhaseSystems, beta: float, tau: float, z: NDArray[np.float64]) -> int:
    """The phase a state starts in: the sign of x_j', or, at x_j' = 0, stick when the holding
    force is within mu beta, else slip in its direction."""
    v = z[systems.n + systems.j]
    if v != 0.0:
        return 1 if v > 0 else -1
    hold = systems.hold(tau, z)
    return 0 if abs(hold) <= systems.mu * beta else (1 if hold > 0 else -1)


def _saltation(f_before: NDArray[np.float64], f_after: NDArray[np.float64],
               grad: NDArray[np.float64], rate: float) -> NDArray[np.float64]:
    """I + (f+ - f-) grad^T / rate, rate = grad . f- + dg/dtau."""
    out = np.outer(f_after - f_before, grad / rate)
    out.flat[::f_before.size + 1] += 1.0
    return out


def propagate(systems: PhaseSystems, beta: float, start: float, z0: NDArray[np.float64],
              *, duration: float = TWO_PI, jacobian: bool = False) -> Period:
    """Integrate exactly from the state `z0` at `start` over `duration` (<= 2 pi: the event
    grids cover one period); optionally with the monodromy matrix."""
    n, j, level = systems.n, systems.j, systems.mu * beta
    end = start + duration
    tau, z = start, np.array(z0, dtype=float)
    mode = initial_mode(systems, beta, tau, z)
    if mode == 0:
        z[n + j] = 0.0
    phases: list[Phase] = []
    monodromy = np.eye(2 * n) if jacobian else None
    grad_v = np.zeros(2 * n)
    grad_v[n + j] = 1.0
    while True:
        if len(phases) > _MAX_EVENTS:
            raise EventLimitError(f"rho, beta: expected fewer than {_MAX_EVENTS} stick/slip "
                                  f"events per period, got more at rho = {systems.rho!r}, "
                                  f"beta = {beta!r}")
        if mode:
            p = beta * mode
            q = systems.slip.modal(tau, z, p)
            stop = slip_stop(systems, tau, end, q, mode)
            t_end = end if stop is None else stop
            phases.append(Phase(mode, tau, t_end, q, p))
            new_z = systems.slip.state(t_end, tau, q, p)
            if monodromy is not None:
                monodromy = systems.slip.transition(t_end - tau) @ monodromy
            if stop is None:
                return Period(start, end, tuple(phases), new_z, monodromy)
            new_z[n + j] = 0.0
            hold = systems.hold(stop, new_z)
            new_mode = 0 if abs(hold) <= level else (1 if hold > 0 else -1)
            if monodromy is not None:
                before = systems.slip_field(stop, new_z, mode, beta)
                after = (systems.stick_field(stop, new_z) if new_mode == 0
                         else systems.slip_field(stop, new_z, new_mode, beta))
                monodromy = _saltation(before, after, grad_v, before[n + j]) @ monodromy
        else:
            x_stuck = float(z[j])
            q = systems.stick.modal(tau, z[systems.free_state], x_stuck)
            release = breakaway(systems, beta, tau, end, q, x_stuck)
            t_end = end if release is None else release
            phases.append(Phase(0, tau, t_end, q, x_stuck))
            new_z = np.zeros(2 * n)
            new_z[systems.free_state] = systems.stick.state(t_end, tau, q, x_stuck)
            new_z[j] = x_stuck
            if monodromy is not None:
                monodromy = systems.stick_transition(t_end - tau) @ monodromy
            if release is None:
                return Period(start, end, tuple(phases), new_z, monodromy)
            hold = systems.hold(release, new_z)
            new_mode = 1 if hold > 0 else -1
            if monodromy is not None:
                before = systems.stick_field(release, new_z)
                after = systems.slip_field(release, new_z, new_mode, beta)
                rate = systems.hold_grad @ before + systems.hold_sin * math.cos(release)
                monodromy = _saltation(before, after, systems.hold_grad, rate) @ monodromy
        tau, z, mode = t_end, new_z, new_mode
