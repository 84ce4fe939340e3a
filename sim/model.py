"""The paper's model: chains of masses, springs, viscous dampers and at most one Coulomb contact.

Two layers:

- `Structure`: masses and spring-damper `Element`s between two masses or a mass and the ground, in
  any consistent units (SI for the rig plant, the paper's m = k = 1 for its groups). Damage is an
  operation on a structure: `detach` (a member becomes its own DOF, Fig. 4) and `scale_element`
  (a damper loses capacity, Fig. 5).
- `Chain`: a structure normalized by a reference mass m and stiffness k (the paper's m, k), with a
  driven DOF d, at most one contact DOF j and the static/kinetic ratio mu. With tau = omega t,
  rho = omega / sqrt(k/m) and xbar = x k / Q0, its equation of motion is the paper's Eq. (3)

      rho^2 M xbar'' + rho C xbar' + K xbar + beta f e_j = sin(tau) e_d,

  with M = masses / m, K = stiffnesses / k, C = damping / sqrt(m k) (C is written without the rho of
  Eq. 6), beta = F0 / Q0, and f = sgn(xbar'_j) while m_j slides, f in [-mu, mu] while it sticks.

The paper's 2-DOF groups (Fig. 1b, Eqs. 4-6, 18-20): masses [gamma, 1 (+ delta while safe)], element
1 = (lambda, alpha c) to the ground, element 2 = (1, c) between the masses; in the connectivity
damage the part delta of mass 2 becomes DOF 3, attached to mass 2 by (nu, eta c). Indices are
0-based in code and 1-based in configuration files and in the paper.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Chain",
    "Element",
    "ModelError",
    "Structure",
    "paper_structure",
]


class ModelError(ValueError):
    """A model parameter is nonphysical or out of range; the message names the parameter."""


def _require(ok: bool, name: str, expected: str, actual: object) -> None:
    if not ok:
        raise ModelError(f"{name}: expected {expected}, got {actual!r}")


@dataclass(frozen=True)
class Element:
    """Spring `k` and viscous damper `c` in parallel between masses `a` and `b` (None: ground)."""

    a: int
    b: int | None
    k: float
    c: float


@dataclass(frozen=True)
class Structure:
    """Lumped masses and spring-damper elements in consistent units."""

    masses: tuple[float, ...]
    elements: tuple[Element, ...]
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.masses)
        _require(n >= 1, "masses", "at least one mass", list(self.masses))
        for i, m in enumerate(self.masses):
            _require(bool(np.isfinite(m)) and m > 0, f"masses[{i + 1}]", "a finite value > 0", m)
        for e_i, e in enumerate(self.elements):
            name = f"elements[{e_i + 1}]"
            _require(0 <= e.a < n, f"{name}.a", f"a mass index in 1..{n}", e.a + 1)
            _require(e.b is None or (0 <= e.b < n and e.b != e.a), f"{name}.b",
                     f"ground or another mass index in 1..{n}", None if e.b is None else e.b + 1)
            _require(bool(np.isfinite(e.k)) and e.k >= 0, f"{name}.k", "a finite value >= 0", e.k)
            _require(bool(np.isfinite(e.c)) and e.c >= 0, f"{name}.c", "a finite value >= 0", e.c)
        if not self.labels:
            object.__setattr__(self, "labels", tuple(f"x{i + 1}" for i in range(n)))
        _require(len(self.labels) == n, "labels", f"{n} labels", list(self.labels))

    @property
    def n(self) -> int:
        """Number of degrees of freedom."""
        return len(self.masses)

    @classmethod
    def chain(cls, masses: list[float], k: list[float], c: list[float]) -> Structure:
        """The chain of Fig. 1(a): element i joins mass i-1 (the ground for i = 1) to mass i."""
        _require(len(k) == len(masses), "k", f"{len(masses)} values (one per mass)", list(k))
        _require(len(c) == len(masses), "c", f"{len(masses)} values (one per mass)", list(c))
        elements = tuple(Element(i, i - 1 if i else None, float(k[i]), float(c[i]))
                         for i in range(len(masses)))
        return cls(tuple(float(m) for m in masses), elements)

    def with_elements(self, *extra: Element) -> Structure:
        """This structure with further elements (a spring to the ground, a brace, ...)."""
        return replace(self, elements=self.elements + tuple(extra))

    def matrices(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Mass, stiffness and damping matrices (n x n) in the units of the structure."""
        n = self.n
        mass = np.diag(np.asarray(self.masses, dtype=float))
        stiffness = np.zeros((n, n))
        damping = np.zeros((n, n))
        for e in self.elements:
            for matrix, value in ((stiffness, e.k), (damping, e.c)):
                matrix[e.a, e.a] += value
                if e.b is not None:
                    matrix[e.b, e.b] += value
                    matrix[e.a, e.b] -= value
                    matrix[e.b, e.a] -= value
        return mass, stiffness, damping

    def detach(self, mass: int, part_mass: float, k: float, c: float,
               label: str | None = None) -> Structure:
        """Loss of member connectivity: the part `part_mass` of mass `mass` becomes a new DOF,
        attached to what is left of it by the spring `k` and damper `c` (Fig. 4)."""
        _require(0 <= mass < self.n, "detach.mass", f"a mass index in 1..{self.n}", mass + 1)
        left = self.masses[mass] - part_mass
        _require(0 < part_mass and left > 0, "detach.part_mass",
                 f"0 < part_mass < masses[{mass + 1}] = {self.masses[mass]}", part_mass)
        masses = (*self.masses[:mass], left, *self.masses[mass + 1:], part_mass)
        new = Element(self.n, mass, float(k), float(c))
        labels = (*self.labels, label or f"x{self.n + 1}")
        return Structure(masses, (*self.elements, new), labels)

    def scale_element(self, index: int, k_factor: float = 1.0, c_factor: float = 1.0) -> Structure:
        """An element that lost stiffness or damping (a removed damper: `c_factor=0`)."""
        _require(0 <= index < len(self.elements), "scale.element",
                 f"an element index in 1..{len(self.elements)}", index + 1)
        _require(k_factor >= 0, "scale.k_factor", "a value >= 0", k_factor)
        _require(c_factor >= 0, "scale.c_factor", "a value >= 0", c_factor)
        e = self.elements[index]
        scaled = replace(e, k=e.k * k_factor, c=e.c * c_factor)
        return replace(self, elements=(*self.elements[:index], scaled, *self.elements[index + 1:]))


@dataclass(frozen=True)
class Chain:
    """A structure in the paper's non-dimensional form, with its driven DOF and Coulomb contact.

    `mass`, `stiffness`, `damping` are M, K and C of the module docstring (normalized by the
    reference m, k and sqrt(m k)); `driven` is d and `contact` is j (0-based, None: frictionless);
    `mu` >= 1 is the static/kinetic friction ratio.
    """

    mass: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    damping: NDArray[np.float64]
    driven: int
    contact: int | None = None
    mu: float = 1.0
    labels: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        n = self.mass.shape[0]
        for name in ("mass", "stiffness", "damping"):
            a = getattr(self, name)
            _require(a.shape == (n, n), name, f"a {n} x {n} matrix", a.shape)
            _require(bool(np.allclose(a, a.T)), name, "a symmetric matrix", a.tolist())
        _require(bool(np.all(np.linalg.eigvalsh(self.mass) > 0)), "mass",
                 "a positive definite matrix", np.diag(self.mass).tolist())
        _require(0 <= self.driven < n, "driven", f"a DOF in 1..{n}", self.driven + 1)
        _require(self.contact is None or 0 <= self.contact < n, "contact",
                 f"a DOF in 1..{n} or none", None if self.contact is None else self.contact + 1)
        _require(bool(np.isfinite(self.mu)) and self.mu >= 1.0, "mu", "a value >= 1", self.mu)
        if not self.labels:
            object.__setattr__(self, "labels", tuple(f"x{i + 1}" for i in range(n)))
        for name in ("mass", "stiffness", "damping"):
            getattr(self, name).setflags(write=False)

    @property
    def n(self) -> int:
        """Number of degrees of freedom."""
        return self.mass.shape[0]

    @classmethod
    def from_structure(cls, structure: Structure, *, driven: int, contact: int | None = None,
                       mu: float = 1.0, reference_mass: float = 1.0,
                       reference_stiffness: float = 1.0) -> Chain:
        """Normalize `structure` by the reference m and k (the paper's groups use them)."""
        _require(reference_mass > 0, "reference_mass", "a value > 0", reference_mass)
        _require(reference_stiffness > 0, "reference_stiffness", "a value > 0", reference_stiffness)
        mass, stiffness, damping = structure.matrices()
        return cls(mass / reference_mass, stiffness / reference_stiffness,
                   damping / np.sqrt(reference_mass * reference_stiffness),
                   driven=driven, contact=contact, mu=mu, labels=structure.labels)

    def free_dofs_when_stuck(self) -> NDArray[np.intp]:
        """The DOFs that still move while the contact mass sticks (all DOFs if frictionless)."""
        return np.array([i for i in range(self.n) if i != self.contact], dtype=np.intp)

    def stuck(self) -> Chain:
        """The fully-stuck system: the contact mass replaced by a wall (Sec. 2.3, Eqs. 21-26).

        The driven DOF keeps its meaning; raises `ModelError` if the driven mass is the contact mass
        (then nothing moves while it sticks).
        """
        _require(self.contact is not None, "contact", "a contact DOF for a fully-stuck system",
                 None)
        _require(self.contact != self.driven, "contact",
                 "a contact DOF other than the driven DOF for a fully-stuck FRF", self.contact + 1)
        keep = self.free_dofs_when_stuck()
        sub = np.ix_(keep, keep)
        return Chain(self.mass[sub].copy(), self.stiffness[sub].copy(), self.damping[sub].copy(),
                     driven=int(np.flatnonzero(keep == self.driven)[0]), contact=None,
                     mu=self.mu, labels=tuple(self.labels[i] for i in keep))

    def frictionless(self) -> Chain:
        """The same chain without its contact (beta = 0)."""
        return replace(self, contact=None)


def paper_structure(*, lam: float, gamma: float, alpha: float, c: float, delta: float = 0.0
                    ) -> Structure:
    """The paper's safe 2-DOF structure (Eqs. 4-6, 18-20) in units of m and k.

    lam = k1/k, gamma = m1/m, alpha = c1/c, c = c/sqrt(m k) (the coefficient of Eq. 6 without rho),
    delta: the part of mass 2 that is a member which can lose connectivity (m2 = m (1 + delta)).
    """
    for name, value in (("lambda", lam), ("gamma", gamma), ("alpha", alpha), ("c", c),
                        ("delta", delta)):
        _require(bool(np.isfinite(value)) and value >= 0, name, "a finite value >= 0", value)
    _require(gamma > 0, "gamma", "a value > 0", gamma)
    return Structure.chain([gamma, 1.0 + delta], [lam, 1.0], [alpha * c, c])
