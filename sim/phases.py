"""The linear phases of the paper's chain at one frequency ratio: sliding and stuck.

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
state at the phase start tau_a (`LinearSystem`). The decompositions depend on rho only
(`PhaseSystems`), so a sweep over beta reuses them, and what does not depend on rho is computed
once per chain. The stuck system's FRF and the holding-force amplitude of the fully-stuck orbit
need no decomposition, so a fully-stuck point costs two small linear solves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from sim.model import Chain, ModelError

__all__ = ["TWO_PI", "LinearSystem", "PhaseSystems"]

TWO_PI = 2.0 * math.pi
_POINTS_PER_OSCILLATION = 24  # event grid points per period of the fastest eigenvalue (and 2 pi)
_MAX_DEFECT = 1e10  # condition number of the eigenvectors beyond which a phase is rejected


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
