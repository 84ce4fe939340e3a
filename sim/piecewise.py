"""Exact solution of the stick and slip phases of the paper's chain over one forcing period.

Non-dimensional units of `sim.model`: tau = omega t, state z = (x, x') with ' = d/dtau, forces
relative to Q0. Between two events the chain is linear:

- m_j slides with s = sgn(x_j') (all n DOFs, state of size 2n):
      rho^2 M x'' + rho C x' + K x = sin(tau) e_d - beta s e_j;
- m_j sticks at x_j = x_j* (x_j' = 0); the other DOFs f (state of size 2(n - 1)) obey
      rho^2 M_ff x_f'' + rho C_ff x_f' + K_ff x_f = sin(tau) e_d,f - K_fj x_j*,
  and the contact supplies the holding force (the term beta f of Eq. 3)
      lam(tau) = delta_jd sin(tau) - (K x + rho C x' + rho^2 M x'')_j        (x_j'' = 0),
  which stays within the static level, |lam| <= mu beta.

Each phase is solved in closed form from the eigendecomposition of its state matrix A = V L V^-1:
z(tau) = V exp(L (tau - tau_a)) q + Im(Z e^{i tau}) + p z_c, where Z = (X, i X) is the harmonic
particular solution (X the FRF of that system), z_c the static response per unit of the constant
load p (p = beta s while sliding, p = x_j* while stuck) and q the modal coordinates fixed by the
state at the phase start tau_a. The decompositions depend on rho only (`PhaseSystems`), so a sweep
over beta reuses them. Events are a stop (x_j' = 0 while sliding; m_j then sticks if
|lam| <= mu beta, else it slides on in the direction of lam) and a breakaway (|lam| = mu beta while
stuck). Each is bracketed on a grid of at least 24 points per period of the fastest eigenvalue
(precomputed exponentials), value and slope: a sign change between two grid points, or a local
minimum of the event function between them that reaches zero (a grazing event the values alone
miss), and then located by safeguarded Newton on the exact solution. What can still be missed is
a dip within the first grid step of a phase, or two extrema within one grid step.

The stuck system's FRF and the holding-force amplitude of the fully-stuck orbit need no
decomposition, so a fully-stuck point costs two small linear solves.

The monodromy matrix of one period (`propagate(..., jacobian=True)`) is the product of the phase
transition matrices V exp(L dtau) V^-1 and the saltation matrices at the events,
S = I + (f+ - f-) grad(g)^T / (grad(g) . f- + dg/dtau) for an event g(z, tau) = 0 between the
vector fields f- and f+.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from sim.model import Chain, ModelError

__all__ = ["EventLimitError", "LinearSystem", "Period", "Phase", "PhaseSystems", "initial_mode",
           "propagate"]

TWO_PI = 2.0 * math.pi
Scalar = Callable[[float], tuple[float, float]]  # tau -> (value, derivative) of an event function
_POINTS_PER_OSCILLATION = 24  # grid points per period of the fastest eigenvalue (and per 2 pi)
_MAX_DEFECT = 1e10  # condition number of the eigenvectors beyond which a phase is rejected
_MAX_EVENTS = 10000  # events in one call of `propagate` before it gives up (chattering)


class EventLimitError(ValueError):
    """More than 10000 stick/slip events in one period at this (rho, beta)."""


@dataclass(frozen=True)
class _Operator:
    """The rho-independent parts of one phase's equation, rho^2 M x'' + rho C x' + K x =
    sin(tau) b - p u: M^-1 K, M^-1 C, the force b and the static response to the unit load."""

    mass: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    damping: NDArray[np.float64]
    force: NDArray[np.float64]
    mass_stiffness: NDArray[np.float64]  # M^-1 K
    mass_damping: NDArray[np.float64]  # M^-1 C
    static: NDArray[np.float64]  # (2m,): (-K^-1 u, 0)

    @classmethod
    def of(cls, mass: NDArray[np.float64], stiffness: NDArray[np.float64],
           damping: NDArray[np.float64], force: NDArray[np.float64],
           load: NDArray[np.float64]) -> _Operator:
        m = mass.shape[0]
        inv_mass = np.linalg.inv(mass) if m else mass
        static = -np.linalg.solve(stiffness, load) if m else np.zeros(0)
        return cls(mass, stiffness, damping, force, inv_mass @ stiffness, inv_mass @ damping,
                   np.concatenate([static, np.zeros(m)]))

    def state_matrix(self, rho: float) -> NDArray[np.float64]:
        """A of z' = A z for rho^2 M x'' + rho C x' + K x = 0, z = (x, x')."""
        m = self.mass.shape[0]
        state = np.zeros((2 * m, 2 * m))
        state[:m, m:] = np.eye(m)
        state[m:, :m] = -self.mass_stiffness / rho**2
        state[m:, m:] = -self.mass_damping / rho
        return state

    def amplitude(self, rho: float) -> NDArray[np.complex128]:
        """X = (K - rho^2 M + i rho C)^-1 b; `ModelError` at an undamped resonance."""
        m = self.mass.shape[0]
        if not m:
            return np.zeros(0, dtype=complex)
        try:
            out = np.linalg.solve(self.stiffness - rho**2 * self.mass + 1j * rho * self.damping,
                                  self.force.astype(complex))
        except np.linalg.LinAlgError:
            out = np.full(m, np.inf + 0j)
        if not np.all(np.isfinite(out)):
            raise ModelError(f"rho: expected a frequency ratio away from an undamped natural "
                             f"frequency, got {rho!r}")
        return out


@dataclass(frozen=True)
class LinearSystem:
    """One linear phase: rho^2 M x'' + rho C x' + K x = sin(tau) b - p u, state z = (x, x')."""

    eigenvalues: NDArray[np.complex128]  # (m,) of the state matrix, per unit tau
    vectors: NDArray[np.complex128]  # (m, m) V
    inverse: NDArray[np.complex128]  # (m, m) V^-1
    harmonic: NDArray[np.complex128]  # (m,) Z = (X, i X): particular response Im(Z e^{i tau})
    static: NDArray[np.float64]  # (m,) response to the unit load p = 1: (-K^-1 u, 0)
    step: float  # event grid step in tau
    table: NDArray[np.complex128]  # (k, m) exp(eigenvalues * step * k), k = 0, 1, ...
    slopes: NDArray[np.complex128]  # (k, m) table * eigenvalues (for derivatives)
    phasors: NDArray[np.complex128]  # (k,) exp(i step k)

    @classmethod
    def build(cls, operator: _Operator, rho: float, amplitude: NDArray[np.complex128]
              ) -> LinearSystem:
        """Decompose the phase at `rho` (`amplitude`: its FRF); `ModelError` if defective."""
        m = operator.mass.shape[0]
        eigenvalues, vectors = np.linalg.eig(operator.state_matrix(rho))
        eigenvalues = eigenvalues.astype(complex)
        vectors = vectors.astype(complex)
        inverse = np.linalg.inv(vectors) if m else vectors
        if m and np.linalg.norm(vectors) * np.linalg.norm(inverse) > _MAX_DEFECT:
            raise ModelError(f"damping: expected a diagonalizable phase system at rho = {rho!r} "
                             "(no critically damped mode), got a defective one")
        fastest = max(1.0, float(np.abs(eigenvalues).max(initial=0.0)))
        step = TWO_PI / (_POINTS_PER_OSCILLATION * fastest)
        k = np.arange(math.ceil(TWO_PI / step) + 2)
        table = np.exp(np.outer(step * k, eigenvalues))
        return cls(eigenvalues, vectors, inverse, np.concatenate([amplitude, 1j * amplitude]),
                   operator.static, step, table, table * eigenvalues, np.exp(1j * step * k))

    def modal(self, tau: float, z: NDArray[np.float64], p: float) -> NDArray[np.complex128]:
        """Modal coordinates q of the state `z` at `tau` under the constant load `p`."""
        particular = (self.harmonic * complex(math.cos(tau), math.sin(tau))).imag
        return self.inverse @ (z - particular - p * self.static)

    def state(self, tau: float, start: float, q: NDArray[np.complex128], p: float
              ) -> NDArray[np.float64]:
        """The state at `tau` of the phase that started at `start` with modal coordinates `q`."""
        e = np.exp(self.eigenvalues * (tau - start))
        return ((self.vectors @ (e * q)).real
                + (self.harmonic * complex(math.cos(tau), math.sin(tau))).imag
                + p * self.static)

    def transition(self, duration: float) -> NDArray[np.float64]:
        """d z(tau_a + duration) / d z(tau_a)."""
        return ((self.vectors * np.exp(self.eigenvalues * duration)) @ self.inverse).real


class _ChainParts:
    """Everything about a chain's phases that does not depend on rho."""

    def __init__(self, chain: Chain) -> None:
        if chain.contact is None:
            raise ModelError("contact: expected a contact DOF for stick-slip phases, got None")
        n, j, d = chain.n, chain.contact, chain.driven
        mass, stiffness, damping = chain.mass, chain.stiffness, chain.damping
        if np.linalg.eigvalsh(stiffness).min() <= 1e-12 * np.abs(stiffness).max(initial=1.0):
            raise ModelError("stiffness: expected a positive definite matrix (every DOF held by "
                             "springs to the ground), got a singular one")
        self.chain = chain
        e_d, e_j = np.eye(n)[d], np.eye(n)[j]
        free = chain.free_dofs_when_stuck()
        ff, fj = np.ix_(free, free), (free, j)
        self.free, self.free_state = free, np.concatenate([free, n + free])
        self.slip = _Operator.of(mass, stiffness, damping, e_d, e_j)
        self.stick = _Operator.of(mass[ff], stiffness[ff], damping[ff], e_d[free],
                                  stiffness[fj])
        # Holding force lam = hold_row . z_f + hold_xj x_j* + hold_sin sin(tau), hold_row =
        # -(stiffness part, rho x damping part); G = M_jf M_ff^-1 carries the inertia coupling
        # (zero for a diagonal mass matrix).
        inv_free = np.linalg.inv(mass[ff]) if free.size else np.zeros((0, 0))
        coupling = mass[j, free] @ inv_free if free.size else np.zeros(0)
        self.hold_stiffness = -(stiffness[j, free] - coupling @ stiffness[ff])
        self.hold_damping = -(damping[j, free] - coupling @ damping[ff])
        self.hold_xj = -float(stiffness[j, j] - coupling @ stiffness[fj])
        self.hold_sin = float(e_d[j] - coupling @ e_d[free])
        inv_mass = np.linalg.inv(mass)
        self.slip_force = np.concatenate([np.zeros(n), inv_mass[:, d]])  # / rho^2
        self.slip_friction = np.concatenate([np.zeros(n), -inv_mass[:, j]])  # / rho^2
        self.stick_stiffness = np.zeros((2 * n, 2 * n))  # / rho^2 in the field
        self.stick_damping = np.zeros((2 * n, 2 * n))  # / rho
        self.stick_force = np.zeros(2 * n)  # / rho^2
        if free.size:
            self.stick_stiffness[n + free, :n] = -inv_free @ stiffness[free]
            self.stick_damping[n + free, n:] = -inv_free @ damping[free]
            self.stick_damping[:, n + j] = 0.0
            self.stick_force[n + free] = inv_free @ e_d[free]


_PARTS: dict[int, _ChainParts] = {}


def _parts(chain: Chain) -> _ChainParts:
    """The chain's `_ChainParts`, kept for the last few chains (a sweep reuses them)."""
    parts = _PARTS.get(id(chain))
    if parts is None or parts.chain is not chain:
        if len(_PARTS) >= 8:
            _PARTS.clear()
        parts = _PARTS[id(chain)] = _ChainParts(chain)
    return parts


class PhaseSystems:
    """The slip and stick phases of `chain` at the frequency ratio `rho` (independent of beta).

    The holding-force amplitude of the fully-stuck orbit is available at once; the phase
    decompositions (`slip`, `stick`) are computed when first used.
    """

    def __init__(self, chain: Chain, rho: float) -> None:
        parts = _parts(chain)
        self.parts, self.chain, self.rho = parts, chain, rho
        self.n, self.j, self.d, self.mu = chain.n, chain.contact, chain.driven, chain.mu
        self.free, self.free_state = parts.free, parts.free_state
        n, j = self.n, self.j
        self.hold_row = np.concatenate([parts.hold_stiffness, rho * parts.hold_damping])
        self.hold_xj, self.hold_sin = parts.hold_xj, parts.hold_sin
        self.hold_grad = np.zeros(2 * n)
        self.hold_grad[self.free_state] = self.hold_row
        self.hold_grad[j] = self.hold_xj
        self.stuck_amplitude_vector = parts.stick.amplitude(rho)
        m = self.free.size
        self.hold_harmonic = complex(self.hold_row[:m] @ self.stuck_amplitude_vector
                                     + 1j * (self.hold_row[m:] @ self.stuck_amplitude_vector)
                                     + self.hold_sin)
        self.hold_static = float(self.hold_row @ parts.stick.static + self.hold_xj)

    @cached_property
    def slip(self) -> LinearSystem:
        """The sliding phase (all DOFs)."""
        return LinearSystem.build(self.parts.slip, self.rho, self.parts.slip.amplitude(self.rho))

    @cached_property
    def stick(self) -> LinearSystem:
        """The stuck phase (the DOFs other than j)."""
        return LinearSystem.build(self.parts.stick, self.rho, self.stuck_amplitude_vector)

    @cached_property
    def hold_modal(self) -> NDArray[np.complex128]:
        """hold_row V of the stuck phase: the holding force per modal coordinate."""
        return self.hold_row @ self.stick.vectors

    @cached_property
    def _fields(self) -> tuple[NDArray[np.float64], ...]:
        p, rho = self.parts, self.rho
        return (p.slip.state_matrix(rho),
                p.slip_force / rho**2, p.slip_friction / rho**2,
                self._stick_matrix(), p.stick_force / rho**2)

    def _stick_matrix(self) -> NDArray[np.float64]:
        p, n, free = self.parts, self.n, self.free
        out = p.stick_stiffness / self.rho**2 + p.stick_damping / self.rho
        out[free, n + free] = 1.0
        return out

    def hold(self, tau: float, z: NDArray[np.float64]) -> float:
        """The holding force lam on m_j in the state `z` (with x_j' taken as 0) at `tau`."""
        return float(self.hold_grad @ z + self.hold_sin * math.sin(tau))

    def stuck_amplitude(self) -> float:
        """|lam| amplitude of the fully-stuck orbit with m_j at its rest position."""
        return abs(self.hold_harmonic)

    def stuck_harmonic(self) -> NDArray[np.complex128]:
        """First harmonic (n,) of the fully-stuck orbit (0 on the contact DOF)."""
        out = np.zeros(self.n, dtype=complex)
        out[self.free] = self.stuck_amplitude_vector
        return out

    def stuck_states(self, tau: NDArray[np.float64], x_stuck: float) -> NDArray[np.float64]:
        """z = (x, x') at the times `tau` on the fully-stuck orbit with m_j at `x_stuck`."""
        amplitude = self.stuck_amplitude_vector
        phasor = np.exp(1j * np.asarray(tau, dtype=float))[:, None]
        out = np.zeros((phasor.shape[0], 2 * self.n))
        out[:, self.free_state] = (phasor * np.concatenate([amplitude, 1j * amplitude])).imag \
            + x_stuck * self.parts.stick.static
        out[:, self.j] = x_stuck
        return out

    def slip_field(self, tau: float, z: NDArray[np.float64], s: float, beta: float
                   ) -> NDArray[np.float64]:
        """dz/dtau while m_j slides with sgn(x_j') = s."""
        matrix, force, friction, _, _ = self._fields
        return matrix @ z + math.sin(tau) * force + beta * s * friction

    def stick_field(self, tau: float, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """dz/dtau while m_j sticks (x_j' = x_j'' = 0)."""
        _, _, _, matrix, force = self._fields
        return matrix @ z + math.sin(tau) * force

    def stick_transition(self, duration: float) -> NDArray[np.float64]:
        """d z(tau_a + duration) / d z(tau_a) for the full state while m_j sticks."""
        n, j = self.n, self.j
        out = np.zeros((2 * n, 2 * n))
        out[j, j] = 1.0
        phi = self.stick.transition(duration)
        out[np.ix_(self.free_state, self.free_state)] = phi
        out[self.free_state, j] = self.stick.static - phi @ self.stick.static
        return out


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


def _refine(fun: Scalar, a: float, b: float, fa: float, fb: float) -> float:
    """The root in [a, b] of fun (-> value, derivative) with fun(a) = fa and fun(b) = fb of the
    other sign: from the secant point, Newton steps kept inside the shrinking bracket, bisection
    when a step leaves it."""
    positive_left = fa > 0
    x = a + (b - a) * fa / (fa - fb)
    if not a < x < b:
        x = 0.5 * (a + b)
    for _ in range(100):
        f, df = fun(x)
        if (f > 0) == positive_left:
            a = x
        else:
            b = x
        tol = 4e-16 * max(1.0, abs(x))
        if b - a <= tol or f == 0.0:
            return x
        step = x - f / df if df != 0.0 else 0.5 * (a + b)
        if abs(step - x) <= tol:
            return step
        x = step if a < step < b else 0.5 * (a + b)
    return x


def _terms(eigenvalues: NDArray[np.complex128], weights: NDArray[np.complex128]
           ) -> list[tuple[complex, complex]]:
    return list(zip(eigenvalues.tolist(), weights.tolist(), strict=True))


def _evaluate(terms: list[tuple[complex, complex]], c: complex, dt: float
              ) -> tuple[float, float, float]:
    """F = Re sum w e^{l dt} + Im(c e^{i dt}) and its first two derivatives (plain complex
    arithmetic: faster than numpy for a few terms)."""
    value = slope = curvature = 0j
    for eigenvalue, weight in terms:
        e = cmath.exp(eigenvalue * dt) * weight
        value += e
        slope += eigenvalue * e
        curvature += eigenvalue * eigenvalue * e
    ph = c * complex(math.cos(dt), math.sin(dt))
    return value.real + ph.imag, slope.real + ph.real, curvature.real - ph.imag


def _grid_count(system: LinearSystem, start: float, end: float) -> int:
    """How many grid times start + k step (k = 1..) lie strictly before `end`."""
    count = min(int((end - start) / system.step), system.table.shape[0] - 1)
    while count > 0 and start + count * system.step >= end:
        count -= 1
    return count


def _first_root(system: LinearSystem, r: NDArray[np.complex128], c: complex, start: float,
                end: float, branches: list[tuple[float, float]]) -> tuple[float, int] | None:
    """The first tau in (start, end] where one of g_b = sigma_b F + kappa_b (>= 0 at `start`)
    reaches 0, and which b; F(tau) = Re sum r e^{L (tau - start)} + Im(c e^{i (tau - start)}).

    F and F' are sampled at start + k step (k = 1..count) and at `end`. A sign change between
    two samples is bracketed there; a dip below 0 between two samples (a grazing event the
    grid does not see) is found at the local minimum of g_b, where its slope changes sign; only
    a dip inside the first grid step can be missed.
    """
    terms = _terms(system.eigenvalues, r)
    count = _grid_count(system, start, end)
    phasors = c * system.phasors[1:count + 1]
    f, df = np.empty(count + 1), np.empty(count + 1)
    f[:count] = (system.table[1:count + 1] @ r).real + phasors.imag
    df[:count] = (system.slopes[1:count + 1] @ r).real + phasors.real
    f[count], df[count], _ = _evaluate(terms, c, end - start)
    # how far F can sag between two grid points below the lower of them: step^2 / 8 max|F''|
    sag = system.step**2 / 8 * (float(np.abs(r * system.eigenvalues**2).sum()) + abs(c))
    step = system.step

    def time(i: int) -> float:
        return start + (i + 1) * step if i < count else end

    found: tuple[float, int] | None = None
    for index, (sigma, kappa) in enumerate(branches):

        def g(tau: float, sigma: float = sigma, kappa: float = kappa) -> tuple[float, float]:
            value, slope, _ = _evaluate(terms, c, tau - start)
            return sigma * value + kappa, sigma * slope

        def dg(tau: float, sigma: float = sigma) -> tuple[float, float]:
            _, slope, curvature = _evaluate(terms, c, tau - start)
            return sigma * slope, sigma * curvature

        root = _branch_root(g, dg, start, time, sigma * f + kappa, sigma * df, sag)
        if root is not None and (found is None or root < found[0]):
            found = (root, index)
    return found


def _branch_root(g: Scalar, dg: Scalar, start: float, time: Callable[[int], float],
                 values: NDArray[np.float64], slopes: NDArray[np.float64],
                 sag: float) -> float | None:
    """`_first_root` for one function g, given its values and slopes at the sample times
    `time(i)` and a bound `sag` on how far it can fall between two samples below the lower."""
    hits = np.flatnonzero(values <= 0.0)
    k = int(hits[0]) if hits.size else values.size
    pairs = max(k - 1, 0)  # grid intervals wholly before the first sign change
    dips = ((slopes[:pairs] < 0.0) & (slopes[1:pairs + 1] > 0.0)
            & (np.minimum(values[:pairs], values[1:pairs + 1]) <= sag))
    for m in np.flatnonzero(dips):
        bottom = _refine(dg, time(m), time(m + 1), slopes[m], slopes[m + 1])
        low = g(bottom)[0]
        if low <= 0.0:
            return _refine(g, time(m), bottom, values[m], low)
    if k == values.size:
        return None
    if k > 0:
        return _refine(g, time(k - 1), time(k), values[k - 1], values[k])
    right, f_right = time(0), values[0]
    for _ in range(40):  # g has a root at (or next to) the start: find where g > 0 after it
        left = start + 0.5 * (right - start)
        f_left = g(left)[0]
        if f_left > 0.0:
            return _refine(g, left, right, f_left, f_right)
        right, f_right = left, f_left
    return start


def _slip_stop(systems: PhaseSystems, start: float, end: float, q: NDArray[np.complex128],
               s: int) -> float | None:
    """First tau in (start, end] where s x_j' reaches 0, or None."""
    system, row = systems.slip, systems.n + systems.j
    c = system.harmonic[row] * complex(math.cos(start), math.sin(start))
    found = _first_root(system, system.vectors[row] * q, c, start, end, [(float(s), 0.0)])
    return None if found is None else found[0]


def _breakaway(systems: PhaseSystems, beta: float, start: float, end: float,
               q: NDArray[np.complex128], x_stuck: float) -> float | None:
    """First tau in (start, end] where |lam| reaches mu beta while stuck, or None."""
    level = systems.mu * beta
    c = systems.hold_harmonic * complex(math.cos(start), math.sin(start))
    offset = systems.hold_static * x_stuck
    # lam = F + offset: level - lam >= 0 and level + lam >= 0 while stuck
    found = _first_root(systems.stick, systems.hold_modal * q, c, start, end,
                        [(-1.0, level - offset), (1.0, level + offset)])
    return None if found is None else found[0]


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
            stop = _slip_stop(systems, tau, end, q, mode)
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
            release = _breakaway(systems, beta, tau, end, q, x_stuck)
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
