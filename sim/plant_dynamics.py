"""The plant's linear parts (SI): the assembled mechanical system and its exact ZOH discretization.

Between joint events the plant is linear. With the inputs held over a piece of the cycle, the
augmented state z = [u; x], inputs u = [drive_v, ambient force, phi_1 .. phi_nc] (phi_i: the
friction force on contact i, -s_i F_k,i while it slides, 0 while it sticks), state x = [positions,
velocities, amplifier force], obeys z' = Z_S z, where S says which contacts stick: the position
and velocity rows of a stuck contact are zero, so it stays where it stopped. The exact solution
over a piece dt is z(dt) = expm(Z_S dt) z(0). `Discretization` caches, per stick configuration S
(lazily, a `Configuration`) and per dyadic level L (piece = cycle / 2^L), the rows of
expm(Z_S dt) for the next state, stacked with the observation rows (holding forces, their rates,
contact velocities, true force, driven displacement) of the state at the end of the piece, so one
matrix-vector product per cycle gives both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from sim.model import Element, Structure
from sim.plant_config import Exciter

__all__ = [
    "FRICTION0",
    "LEVELS",
    "Assembly",
    "Configuration",
    "Contact",
    "Discretization",
    "assemble",
]

FRICTION0 = 2
"""Index in z of the first contact's friction force (after the drive and the ambient force)."""

LEVELS = 10
"""Finest dyadic level: events are located to cycle / 2^10 (1 us at 1 ms), then inside it."""

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class Contact:
    """The Coulomb joints on one DOF (their levels summed): static and kinetic levels, N."""

    dof: int
    static_n: float
    kinetic_n: float
    names: tuple[str, ...]


@dataclass(frozen=True)
class Assembly:
    """Structure + exciter as one mechanical system: diagonal mass (kg), stiffness (N/m) and damping
    (N s/m) matrices, contacts, the driven DOF, the actuator DOF (None in direct mode), the force
    gain (N/V) and the amplifier's rate 2 pi bandwidth (1/s, 0 in direct mode)."""

    mass: NDArray[np.float64]
    stiffness: Matrix
    damping: Matrix
    contacts: tuple[Contact, ...]
    driven: int
    actuator: int | None
    gain_n_per_v: float
    amplifier_rate: float
    labels: tuple[str, ...]

    @property
    def n_dof(self) -> int:
        """Mechanical DOFs (structure, plus the actuator in stinger mode)."""
        return self.mass.shape[0]

    @property
    def n_inputs(self) -> int:
        """Drive, ambient force, and one friction force per contact."""
        return FRICTION0 + len(self.contacts)

    @property
    def n_state(self) -> int:
        """Positions, velocities and (stinger mode) the amplifier force."""
        return 2 * self.n_dof + (self.actuator is not None)

    @property
    def n_z(self) -> int:
        """Length of the augmented state [u; x]."""
        return self.n_inputs + self.n_state

    def pos(self, dof: int) -> int:
        """Index of a DOF's position in z."""
        return self.n_inputs + dof

    def vel(self, dof: int) -> int:
        """Index of a DOF's velocity in z."""
        return self.n_inputs + self.n_dof + dof

    @property
    def amp(self) -> int:
        """Index of the amplifier force in z (stinger mode)."""
        return self.n_inputs + 2 * self.n_dof

    def flow(self, stuck: tuple[bool, ...]) -> Matrix:
        """Z_S: z' = Z_S z in the stick configuration `stuck` (one flag per contact)."""
        n, nz = self.n_dof, self.n_z
        z = np.zeros((nz, nz))
        inv_m = 1.0 / self.mass
        for i in range(n):
            z[self.pos(i), self.vel(i)] = 1.0
        p, v = slice(self.pos(0), self.pos(0) + n), slice(self.vel(0), self.vel(0) + n)
        z[v, p] = -inv_m[:, None] * self.stiffness
        z[v, v] = -inv_m[:, None] * self.damping
        for i, c in enumerate(self.contacts):
            z[self.vel(c.dof), FRICTION0 + i] = inv_m[c.dof]
        z[self.vel(self.driven), 1] = inv_m[self.driven]
        if self.actuator is None:
            z[self.vel(self.driven), 0] = self.gain_n_per_v * inv_m[self.driven]
        else:
            z[self.vel(self.actuator), self.amp] = inv_m[self.actuator]
            z[self.amp, 0] = self.amplifier_rate * self.gain_n_per_v
            z[self.amp, self.amp] = -self.amplifier_rate
        for c, is_stuck in zip(self.contacts, stuck, strict=True):
            if is_stuck:
                z[self.pos(c.dof)] = 0.0
                z[self.vel(c.dof)] = 0.0
        return z

    def holding_rows(self) -> Matrix:
        """Per contact: the force on its mass from everything but friction (N), a row on z; a stuck
        contact holds while |this| <= its static level, a sliding one accelerates by
        (this + phi_i) / m."""
        free = self.flow(tuple(False for _ in self.contacts))
        rows = np.zeros((len(self.contacts), self.n_z))
        for i, c in enumerate(self.contacts):
            rows[i] = free[self.vel(c.dof)] * self.mass[c.dof]
            rows[i, FRICTION0:self.n_inputs] = 0.0
        return rows

    def force_row(self) -> Matrix:
        """The true force on the driven mass from the exciter (N), a row on z: the stinger force
        in stinger mode, the applied force in direct mode."""
        row = np.zeros(self.n_z)
        if self.actuator is None:
            row[0] = self.gain_n_per_v
            return row
        k = -self.stiffness[self.driven, self.actuator]
        c = -self.damping[self.driven, self.actuator]
        row[self.pos(self.actuator)], row[self.pos(self.driven)] = k, -k
        row[self.vel(self.actuator)], row[self.vel(self.driven)] = c, -c
        return row

    def observation_rows(self, stuck: tuple[bool, ...]) -> Matrix:
        """Rows on z: holding forces (nc), their rates (nc, N/s, in configuration `stuck`), contact
        velocities (nc, m/s), the true force (N) and the driven displacement (m)."""
        nc = len(self.contacts)
        hold = self.holding_rows()
        rows = np.zeros((3 * nc + 2, self.n_z))
        rows[:nc] = hold
        rows[nc:2 * nc] = hold @ self.flow(stuck)
        for i, c in enumerate(self.contacts):
            rows[2 * nc + i, self.vel(c.dof)] = 1.0
        rows[3 * nc] = self.force_row()
        rows[3 * nc + 1, self.pos(self.driven)] = 1.0
        return rows

    def power_weights(self) -> tuple[Matrix, Matrix]:
        """Symmetric W with z^T W z = viscous power (W) and input power (W): the exciter's (the
        amplifier force times the actuator velocity, or the applied force times the driven
        velocity in direct mode) plus the ambient force's on the driven mass."""
        nz, n = self.n_z, self.n_dof
        viscous = np.zeros((nz, nz))
        v0 = self.vel(0)
        viscous[v0:v0 + n, v0:v0 + n] = self.damping
        power = np.zeros((nz, nz))
        if self.actuator is None:
            a, b, g = 0, self.vel(self.driven), self.gain_n_per_v
        else:
            a, b, g = self.amp, self.vel(self.actuator), 1.0
        power[a, b] = power[b, a] = 0.5 * g
        d = self.vel(self.driven)
        power[1, d] = power[d, 1] = 0.5
        return viscous, power

    def stored_energy(self, z: NDArray[np.float64]) -> float:
        """Kinetic plus elastic energy of the state z, J."""
        n = self.n_dof
        x = z[self.pos(0):self.pos(0) + n]
        v = z[self.vel(0):self.vel(0) + n]
        return float(0.5 * (self.mass @ (v * v)) + 0.5 * (x @ self.stiffness @ x))


def assemble(structure: Structure, driven: int, contacts: tuple[Contact, ...],
             exciter: Exciter) -> Assembly:
    """Structure (SI) + exciter -> `Assembly`; in stinger mode the actuator is the last DOF, joined
    to the driven mass by the stinger, with its own damping, suspension and friction."""
    gain = exciter.amplifier.force_gain_n_per_v
    if exciter.mode == "direct":
        s, actuator, rate = structure, None, 0.0
    else:
        act, sting = exciter.actuator, exciter.stinger
        assert act is not None and sting is not None
        actuator = structure.n
        s = Structure((*structure.masses, act.mass_kg), (
            *structure.elements,
            Element(actuator, driven, sting.stiffness_n_per_m, sting.damping_n_s_per_m),
            Element(actuator, None, act.suspension_n_per_m, act.damping_n_s_per_m),
        ), (*structure.labels, "actuator"))
        if act.static_friction_n > 0 or act.kinetic_friction_n > 0:
            contacts = (*contacts, Contact(actuator, act.static_friction_n,
                                           act.kinetic_friction_n, ("actuator",)))
        rate = 2.0 * np.pi * exciter.amplifier.bandwidth_hz
    mass, stiffness, damping = s.matrices()
    return Assembly(np.diag(mass).copy(), stiffness, damping, contacts, driven, actuator, gain,
                    rate, s.labels)


class Configuration:
    """The cached matrices of one stick configuration `stuck` (one flag per contact).

    `step(level)` is the (n_state + n_obs) x n_z matrix P with P z = [x(dt); obs(dt)] for a piece
    dt = cycle_s / 2^level; `energy(level)` gives Q_visc, Q_in with z^T Q z = the viscous and input
    work over the piece (J), by Van Loan's block exponential. `obs` are the observation rows and
    `input_deps` the (row, drive coefficient, ambient coefficient) of the observations that depend
    on those two inputs directly.
    """

    def __init__(self, assembly: Assembly, cycle_s: float, stuck: tuple[bool, ...]) -> None:
        self.assembly = assembly
        self.cycle_s = cycle_s
        self.stuck = stuck
        self.flow = assembly.flow(stuck)
        self.obs = assembly.observation_rows(stuck)
        self.input_deps = [(r, float(self.obs[r, 0]), float(self.obs[r, 1]))
                           for r in range(self.obs.shape[0]) if self.obs[r, 0] or self.obs[r, 1]]
        self._steps: list[Matrix | None] = [None] * (LEVELS + 1)
        self._energy: list[tuple[Matrix, Matrix] | None] = [None] * (LEVELS + 1)

    def step(self, level: int) -> Matrix:
        """[state rows of expm(Z_S dt); observation rows @ expm(Z_S dt)], dt = cycle / 2^level."""
        p = self._steps[level]
        if p is None:
            e = scipy.linalg.expm(self.flow * (self.cycle_s / 2 ** level))
            p = np.ascontiguousarray(np.vstack([e[self.assembly.n_inputs:], self.obs @ e]))
            self._steps[level] = p
        return p

    def energy(self, level: int) -> tuple[Matrix, Matrix]:
        """Q_visc, Q_in of a piece: the integral over dt of e^{Z^T t} W e^{Z t}."""
        q = self._energy[level]
        if q is None:
            nz = self.flow.shape[0]
            dt = self.cycle_s / 2 ** level
            out = []
            for w in self.assembly.power_weights():
                big = np.zeros((2 * nz, 2 * nz))
                big[:nz, :nz] = -self.flow.T
                big[:nz, nz:] = w
                big[nz:, nz:] = self.flow
                f = scipy.linalg.expm(big * dt)
                out.append(f[nz:, nz:].T @ f[:nz, nz:])
            q = self._energy[level] = (out[0], out[1])
        return q


class Discretization:
    """Exact ZOH steps of an `Assembly`: a lazily built `Configuration` per stick configuration."""

    def __init__(self, assembly: Assembly, cycle_s: float) -> None:
        self.assembly = assembly
        self.cycle_s = cycle_s
        self._configurations: dict[tuple[bool, ...], Configuration] = {}

    def configuration(self, stuck: tuple[bool, ...]) -> Configuration:
        """The cached matrices of stick configuration `stuck`."""
        c = self._configurations.get(stuck)
        if c is None:
            c = self._configurations[stuck] = Configuration(self.assembly, self.cycle_s, stuck)
        return c

    @property
    def n_configurations(self) -> int:
        """Stick configurations met so far."""
        return len(self._configurations)

    def highest_frequency_hz(self) -> float:
        """Highest undamped natural frequency with every contact free, Hz (stuck configurations
        have lower ones: constraints interlace the eigenvalues)."""
        a = self.assembly
        lam = scipy.linalg.eigh(a.stiffness, np.diag(a.mass), eigvals_only=True)
        return float(np.sqrt(max(lam.max(), 0.0)) / (2 * np.pi))
