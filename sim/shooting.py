"""Periodic orbits of the stick-slip chain as fixed points of a section map.

At a section tau_s the orbit is a fixed point z = G(z) of z = (x, x'): the period map P, or for a
symmetric orbit, z(tau + pi) = -z(tau), the half-period map G(z) = -z(tau_s + pi) (P = G o G;
`sim.piecewise.Period.completed`). Three ways to find it, all on the exact map of
`sim.piecewise.propagate`:

- Newton's method with the exact Jacobian (monodromy with saltation matrices), the step halved
  when the residual does not fall, the section moved into the middle of the longest slip phase
  when it sits near an event. Quadratic where the map is smooth; it stalls where an iterate's
  stick/slip pattern changes (a grazing orbit: a slip phase whose velocity nearly touches zero,
  a stick phase whose holding force nearly reaches the static level).
- Anderson-accelerated iteration (depth 5) of the map, the fallback: the map is continuous
  across pattern changes and, for mu = 1, does not expand the energy of the difference of two
  states (the friction law is monotone), so plain iteration converges, and the acceleration
  makes that tens of evaluations instead of hundreds.
- Plain iteration of P (time marching), which follows the physical transient: used from rest
  for mu > 1, where the orbit reached depends on the history, until its pattern repeats.

`residual` everywhere: max|G(z) - z| / max|z|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim.phases import TWO_PI, PhaseSystems
from sim.piecewise import Period, propagate

__all__ = ["Outcome", "Shooting"]

_MIN_DAMPING = 0.2  # Newton gives up below this fraction of its step
_SLOW = 0.9  # a Newton step must reduce the residual at least by this factor
_DEPTH = 5  # Anderson history
_ANDERSON_STEPS = 300  # map evaluations before Anderson gives up
_MARCH_PERIODS = 5000  # periods of time marching before a point is given up
_REPEATS = 2  # identical stick/slip patterns in a row before a march is polished


@dataclass(frozen=True)
class Outcome:
    """A fixed point (or the last iterate): `method` "newton", "anderson", "iteration",
    "stuck" (a march that stuck for good) or "failed"."""

    converged: bool
    section: float
    z: NDArray[np.float64]
    period: Period
    residual: float
    method: str


class Shooting:
    """The section map at one (rho, beta) and the solvers on it; `evaluations` counts maps."""

    def __init__(self, systems: PhaseSystems, beta: float, tol: float, max_iter: int,
                 half: bool) -> None:
        self.systems, self.beta, self.tol, self.max_iter = systems, beta, tol, max_iter
        self.half = half
        self.level = systems.mu * beta
        self.evaluations = 0

    def map(self, section: float, z: NDArray[np.float64], jacobian: bool = False
            ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, Period]:
        """G(z), its Jacobian (or None) and the full period through z."""
        self.evaluations += 1
        if not self.half:
            period = propagate(self.systems, self.beta, section, z, jacobian=jacobian)
            return period.end_state, period.monodromy, period
        half = propagate(self.systems, self.beta, section, z, duration=math.pi,
                         jacobian=jacobian)
        jac = None if half.monodromy is None else -half.monodromy
        return -half.end_state, jac, half.completed()

    @staticmethod
    def residual(image: NDArray[np.float64], z: NDArray[np.float64]) -> float:
        return float(np.abs(image - z).max() / max(np.abs(z).max(), 1e-300))

    def reseat(self, period: Period) -> tuple[float, NDArray[np.float64]] | None:
        """A better section (tau_s, z) in the middle of the longest slip phase, or None if the
        current one sits well inside a slip phase at least half as long as the longest."""
        phases = period.phases
        first, last = phases[0], phases[-1]
        wrap = len(phases) > 1 and first.mode != 0 and first.mode == last.mode
        spans = [(ph.start, ph.end) for ph in phases if ph.mode]
        if not spans:
            return None
        if wrap:  # the slip phase through the section: [last.start, first.end + 2 pi]
            spans = [*spans[1:-1], (last.start, first.end + TWO_PI)]
        a, b = max(spans, key=lambda span: span[1] - span[0])
        if first.mode:
            current = (last.start, first.end + TWO_PI) if wrap else (first.start, first.end)
            centre = period.start + TWO_PI if wrap else period.start
            length = current[1] - current[0]
            inside = min(centre - current[0], current[1] - centre) > 0.2 * length
            if inside and length >= 0.5 * (b - a):
                return None
        middle = 0.5 * (a + b)
        x, v = period.sample(self.systems, np.array([middle]))
        return math.fmod(middle, TWO_PI), np.concatenate([x[0], v[0]])

    def newton(self, section: float, z: NDArray[np.float64]) -> tuple[Outcome, Outcome]:
        """Damped Newton on G(z) - z: (its last iterate, its best iterate)."""
        eye = np.eye(z.size)
        best_residual, damping = math.inf, 1.0
        base, step = z, np.zeros_like(z)
        image, jac, period = self.map(section, z, jacobian=True)
        residual = self.residual(image, z)
        best = Outcome(False, section, z, period, residual, "newton")
        for _ in range(self.max_iter):
            if residual < best.residual:
                best = Outcome(residual <= self.tol, section, z, period, residual, "newton")
            if residual <= self.tol:
                return best, best
            if residual > _SLOW * best_residual:  # no quadratic progress: halve the last step
                if damping < _MIN_DAMPING:
                    break
                damping *= 0.5
                z = base + damping * step
            else:
                moved = self.reseat(period)
                if moved is not None:
                    section, z = moved
                    best_residual = math.inf
                    image, jac, period = self.map(section, z, jacobian=True)
                    residual = self.residual(image, z)
                    continue
                assert jac is not None
                try:
                    step = np.linalg.solve(jac - eye, z - image)
                except np.linalg.LinAlgError:
                    break
                base, best_residual, damping = z, residual, 1.0
                z = z + step
            image, jac, period = self.map(section, z, jacobian=True)
            residual = self.residual(image, z)
        last = Outcome(residual <= self.tol, section, z, period, residual, "newton")
        return last, best

    def anderson(self, section: float, z: NDArray[np.float64]) -> Outcome:
        """Anderson-accelerated iteration z <- G(z) (depth 5), restarted from the best iterate
        when an extrapolation goes astray."""
        images: list[NDArray[np.float64]] = []
        defects: list[NDArray[np.float64]] = []
        best: Outcome | None = None
        for _ in range(_ANDERSON_STEPS):
            image, _, period = self.map(section, z)
            residual = self.residual(image, z)
            if best is None or residual < best.residual:
                best = Outcome(residual <= self.tol, section, z, period, residual, "anderson")
            if residual <= self.tol:
                return best
            if residual > 100.0 * best.residual:  # restart from the best iterate, plainly
                images, defects = [], []
                z = best.z
                continue
            images.append(image)
            defects.append(image - z)
            images, defects = images[-_DEPTH - 1:], defects[-_DEPTH - 1:]
            if len(defects) > 1:
                d_defects = np.diff(np.array(defects), axis=0).T
                d_images = np.diff(np.array(images), axis=0).T
                gamma = np.linalg.lstsq(d_defects, defects[-1], rcond=None)[0]
                z = image - d_images @ gamma
            else:
                z = image
        assert best is not None
        return best

    def solve(self, section: float, z: NDArray[np.float64]) -> Outcome:
        """Newton, then Anderson from Newton's best iterate."""
        last, best = self.newton(section, z)
        if last.converged:
            return last
        return self.anderson(best.section, best.z)

    def stuck_for_good(self, period: Period) -> bool:
        """Whether a motion that ends stuck stays stuck for ever: the holding force's bound
        |transient| + |harmonic| + |static preload| is within mu beta."""
        last = period.phases[-1]
        s = self.systems
        if last.mode != 0 or np.any(s.stick.eigenvalues.real > 0):
            return False
        q = last.q * np.exp(s.stick.eigenvalues * (last.end - last.start))
        bound = np.abs(s.hold_modal * q).sum() + abs(s.hold_harmonic) + abs(s.hold_static * last.p)
        return bool(bound <= self.level)

    def march(self, section: float, z: NDArray[np.float64]) -> Outcome:
        """Iterate the map from (section, z), the physical transient, until it converges,
        sticks for good, or its stick/slip pattern repeats and `solve` polishes it (retried
        every 50 periods while that fails)."""
        pattern: tuple[int, ...] = ()
        repeats = 0
        residual = math.inf
        period = None
        for count in range(_MARCH_PERIODS):
            image, _, period = self.map(section, z)
            residual = self.residual(image, z)
            if residual <= self.tol:
                return Outcome(True, section, z, period, residual, "iteration")
            if self.stuck_for_good(period):
                return Outcome(True, section, image, period, residual, "stuck")
            modes = tuple(ph.mode for ph in period.phases)
            repeats = repeats + 1 if modes == pattern else 0
            pattern, z = modes, image
            if repeats >= _REPEATS and any(modes) and (count < 50 or count % 50 == 0):
                polished = self.solve(section, z)
                if polished.converged:
                    return polished
        assert period is not None
        return Outcome(False, section, z, period, residual, "failed")
