"""The exact periodic steady state of the paper's chain under sin(tau) with one Coulomb contact.

Equation (3) in the non-dimensional form of `sim.model`,

    rho^2 M x'' + rho C x' + K x + beta f e_j = sin(tau) e_d,

with f = sgn(x_j') while m_j slides and |beta f| <= mu beta while it sticks. No regularized
friction law: every stick and slip phase is solved in closed form and every event located on that
solution (`sim.piecewise`). The periodic orbit is a fixed point z = P(z) of the one-period map at
a section tau_s inside a slip phase, found by Newton's method with the exact monodromy matrix,
damped by step halving, with plain iteration of P (time marching) as the fallback.

Which orbit is returned (solutions can coexist only for mu > 1):

- mu = 1: the friction law is monotone, so the difference of two solutions loses energy and the
  periodic response is unique, up to the position where a fully stuck contact rests (which does
  not change the first harmonic). If the fully-stuck state is possible (|lam| amplitude
  <= beta, `sim.linear.stuck_possible`) it is returned with m_j at its rest position (or at the
  guess's position, if that is admissible); otherwise Newton starts from `guess` or, without one,
  from the describing-function (equivalent viscous) estimate.
- mu > 1: `guess=None` returns the orbit reached from rest (z = 0 at tau = 0): the period map is
  marched exactly from rest until the stick/slip pattern repeats, then Newton polishes it; a
  fully-stuck start is certified once the holding force cannot reach mu beta any more. With a
  `guess` the solution is continued from it (its stick position or its orbit), and if that branch
  ends there, the march starts from the guess's state: what a slow frequency sweep shows.

`residual` is max|P(z) - z| / max|z| with z = (x, x') at the section (0 for a linear solution).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim.model import Chain, ModelError
from sim.piecewise import TWO_PI, Period, PhaseSystems, propagate

__all__ = ["SteadyState", "steady_state"]

_MARCH_PERIODS = 5000  # periods of time marching before a point is given up
_MIN_DAMPING = 0.2  # Newton gives up (and marching takes over) below this step fraction
_REPEATS = 2  # identical stick/slip patterns in a row before Newton is tried on a march
_MIN_STICK = 1e-9  # stick intervals shorter than this (in tau) are not counted


@dataclass(frozen=True)
class SteadyState:
    """The periodic response at one (rho, beta). Displacements xbar = x k / Q0, time tau.

    `harmonic`: first harmonic X_i = (i / pi) integral_0^{2 pi} x_i e^{-i tau} dtau (Eq. 17), so a
    linear response Im(X e^{i tau}) gives X = the FRF. `regime`: "frictionless" (no contact or
    beta = 0), "continuous" (m_j never sticks), "stick-slip", "stuck" (m_j never moves).
    `stops_per_cycle`: velocity zeros of m_j per period (2 for continuous motion and for a
    frictionless moving m_j, 0 when stuck or without contact); `stick_phases`: stick intervals of
    positive length; `stuck_fraction`: fraction of the period stuck. `residual`: see the module.
    Not converged: `converged` False and `harmonic` NaN. `method`: "linear" (closed form),
    "newton" or "iteration" (marching converged on its own). `tau`, `x`, `v` (x' = dx/dtau):
    the orbit sampled at `samples` points of [0, 2 pi). `section`, `state`: tau_s and z = (x, x')
    there, what a later call continues from (`guess=`).
    """

    rho: float
    beta: float
    harmonic: NDArray[np.complex128]
    regime: str
    stops_per_cycle: int
    stick_phases: int
    stuck_fraction: float
    residual: float
    converged: bool
    iterations: int
    method: str
    tau: NDArray[np.float64] | None = None
    x: NDArray[np.float64] | None = None
    v: NDArray[np.float64] | None = None
    section: float = 0.0
    state: NDArray[np.float64] | None = None


def _check_inputs(chain: Chain, rho: float, beta: float, samples: int, tol: float,
                  max_iter: int, guess: SteadyState | None) -> None:
    checks = [
        (np.isfinite(rho) and rho > 0, "rho", "a finite frequency ratio > 0", rho),
        (np.isfinite(beta) and beta >= 0, "beta", "a finite friction ratio >= 0", beta),
        (int(samples) == samples and samples >= 0, "samples", "an integer >= 0", samples),
        (np.isfinite(tol) and tol > 0, "tol", "a finite tolerance > 0", tol),
        (int(max_iter) == max_iter and max_iter >= 1, "max_iter", "an integer >= 1", max_iter),
    ]
    for ok, name, expected, actual in checks:
        if not ok:
            raise ModelError(f"{name}: expected {expected}, got {actual!r}")
    if guess is not None and (guess.state is None or guess.state.shape != (2 * chain.n,)):
        shape = None if guess.state is None else guess.state.shape
        raise ModelError(f"guess: expected a SteadyState of a chain with {chain.n} DOFs "
                         f"(state of shape {(2 * chain.n,)}), got state shape {shape}")


def _tau_grid(samples: int) -> NDArray[np.float64] | None:
    return TWO_PI * np.arange(samples) / samples if samples else None


def _linear(chain: Chain, rho: float, beta: float, samples: int) -> SteadyState:
    """beta = 0 or no contact: the frictionless response."""
    dynamic = chain.stiffness - rho**2 * chain.mass + 1j * rho * chain.damping
    amplitude = np.linalg.solve(dynamic, np.eye(chain.n)[chain.driven].astype(complex))
    moving = chain.contact is not None and abs(amplitude[chain.contact]) > 0
    tau = _tau_grid(samples)
    x = v = None
    if tau is not None:
        phasor = np.exp(1j * tau)[:, None] * amplitude
        x, v = phasor.imag, phasor.real
    return SteadyState(rho, beta, amplitude, "frictionless", 2 if moving else 0, 0, 0.0, 0.0,
                       True, 0, "linear", tau, x, v, 0.0,
                       np.concatenate([amplitude.imag, amplitude.real]))


class _Solver:
    """Newton shooting and time marching for one (rho, beta).

    With `half` (mu = 1, where the orbit is unique and hence symmetric, z(tau + pi) = -z(tau))
    the map is G(z) = -z(tau_s + pi), half a period; otherwise the period map P.
    """

    def __init__(self, systems: PhaseSystems, beta: float, tol: float, max_iter: int,
                 half: bool) -> None:
        self.systems, self.beta, self.tol, self.max_iter = systems, beta, tol, max_iter
        self.half = half
        self.level = systems.mu * beta
        self.evaluations = 0

    def map(self, section: float, z: NDArray[np.float64], jacobian: bool = False
            ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, Period]:
        """The image of z, its Jacobian (or None) and the full period it belongs to."""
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
            spans = spans[1:-1] + [(last.start, first.end + TWO_PI)]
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

    def newton(self, section: float, z: NDArray[np.float64]
               ) -> tuple[bool, float, NDArray[np.float64], Period, float]:
        """Damped Newton on G(z) - z; returns (converged, section, z, period, residual)."""
        eye = np.eye(z.size)
        best, damping = math.inf, 1.0
        base, step = z, np.zeros_like(z)
        image, jac, period = self.map(section, z, jacobian=True)
        residual = self.residual(image, z)
        for _ in range(self.max_iter):
            if residual <= self.tol:
                return True, section, z, period, residual
            if residual > 0.9 * best:  # no progress: halve the last step
                if damping < _MIN_DAMPING:
                    break
                damping *= 0.5
                z = base + damping * step
            else:
                moved = self.reseat(period)
                if moved is not None:
                    section, z = moved
                    best = math.inf
                    image, jac, period = self.map(section, z, jacobian=True)
                    residual = self.residual(image, z)
                    continue
                assert jac is not None
                try:
                    step = np.linalg.solve(jac - eye, z - image)
                except np.linalg.LinAlgError:
                    break
                base, best, damping = z, residual, 1.0
                z = z + step
            image, jac, period = self.map(section, z, jacobian=True)
            residual = self.residual(image, z)
        return residual <= self.tol, section, z, period, residual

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

    def march(self, section: float, z: NDArray[np.float64]
              ) -> tuple[str, float, NDArray[np.float64], Period | None, float]:
        """Iterate the map from (section, z) until it converges, sticks for good, or its
        stick/slip pattern repeats and Newton polishes it. Returns (outcome, section, z,
        period, residual), outcome "newton", "iteration", "stuck" or "failed"."""
        pattern: tuple[int, ...] = ()
        repeats = 0
        residual = math.inf
        for count in range(_MARCH_PERIODS):
            image, _, period = self.map(section, z)
            residual = self.residual(image, z)
            if residual <= self.tol:
                return "iteration", section, z, period, residual
            if self.stuck_for_good(period):
                return "stuck", section, image, period, residual
            modes = tuple(ph.mode for ph in period.phases)
            repeats = repeats + 1 if modes == pattern else 0
            pattern, z = modes, image
            if repeats >= _REPEATS and any(modes) and (count < 50 or count % 50 == 0):
                done, s_new, z_new, p_new, r_new = self.newton(section, z)
                if done:
                    return "newton", s_new, z_new, p_new, r_new
        return "failed", section, z, None, residual


def _describing_guess(chain: Chain, rho: float, beta: float) -> tuple[float, NDArray[np.float64]]:
    """Section and state of the equivalent-viscous estimate: the first harmonic of the friction
    force, (4 beta / pi) per unit |X_j| of velocity amplitude (continuous sliding)."""
    j = chain.contact
    assert j is not None
    dynamic = chain.stiffness - rho**2 * chain.mass + 1j * rho * chain.damping
    eye = np.eye(chain.n)
    frictionless = np.linalg.solve(dynamic, eye[chain.driven].astype(complex))
    column = np.linalg.solve(dynamic, eye[j].astype(complex))
    g, kappa = column[j], 4.0 * beta / math.pi
    discriminant = abs(frictionless[j]) ** 2 - (kappa * g.real) ** 2
    size = kappa * g.imag + math.sqrt(discriminant) if discriminant > 0 else 0.0
    size = max(size, 1e-3 * abs(frictionless[j]))
    c = kappa / size
    xj = frictionless[j] / (1.0 + 1j * c * g)
    amplitude = frictionless - 1j * c * xj * column
    section = math.fmod(-np.angle(amplitude[j]) + TWO_PI, TWO_PI)
    phasor = amplitude * np.exp(1j * section)
    return section, np.concatenate([phasor.imag, phasor.real])


def _stuck(systems: PhaseSystems, beta: float, x_stuck: float, samples: int,
           iterations: int) -> SteadyState:
    """The fully-stuck orbit with m_j at `x_stuck`."""
    n, j, stick = systems.n, systems.j, systems.stick
    m = stick.eigenvalues.size // 2
    amplitude = np.zeros(n, dtype=complex)
    amplitude[systems.free] = stick.harmonic[:m]

    def states(tau: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.zeros((tau.size, 2 * n))
        out[:, systems.free_state] = (np.exp(1j * tau)[:, None] * stick.harmonic).imag \
            + x_stuck * stick.static
        out[:, j] = x_stuck
        return out

    tau = _tau_grid(samples)
    x = v = None
    if tau is not None:
        z = states(tau)
        x, v = z[:, :n], z[:, n:]
    return SteadyState(systems.rho, beta, amplitude, "stuck", 0, 1, 1.0, 0.0, True, iterations,
                       "linear", tau, x, v, 0.0, states(np.zeros(1))[0])


def _admissible(systems: PhaseSystems, beta: float, x_stuck: float) -> bool:
    """Whether m_j can stay stuck at `x_stuck` for ever (steady holding force within mu beta)."""
    return (systems.stuck_amplitude() + abs(systems.hold_static * x_stuck)
            <= systems.mu * beta)


def _result(solver: _Solver, section: float, z: NDArray[np.float64], period: Period,
            residual: float, converged: bool, method: str, samples: int) -> SteadyState:
    s = solver.systems
    stick = period.stick_phases(_MIN_STICK)
    regime = "stick-slip" if stick else "continuous"
    harmonic = period.harmonic(s) if converged else np.full(s.n, np.nan + 1j * np.nan)
    tau = _tau_grid(samples)
    x = v = None
    if tau is not None:
        x, v = period.sample(s, tau)
    return SteadyState(s.rho, solver.beta, harmonic, regime, period.stops(), stick,
                       period.stuck_time() / TWO_PI, residual, converged, solver.evaluations,
                       method, tau, x, v, section, z.copy())


def steady_state(chain: Chain, rho: float, beta: float, *, guess: SteadyState | None = None,
                 samples: int = 0, tol: float = 1e-10, max_iter: int = 50) -> SteadyState:
    """The periodic steady state at frequency ratio `rho` and friction ratio `beta`.

    `guess`: None starts from rest (see the module for what that means for mu = 1 and mu > 1), a
    SteadyState (of this chain, any rho and beta) continues from its orbit. `samples`: points of
    the orbit to return over one period. `tol`: on the periodicity residual. `max_iter`: Newton
    iterations per attempt (`iterations` counts every evaluation of the period map). A point that
    does not converge comes back with `converged=False` and a NaN `harmonic`.
    """
    _check_inputs(chain, rho, beta, samples, tol, max_iter, guess)
    rho, beta = float(rho), float(beta)
    if chain.contact is None or beta == 0.0:
        return _linear(chain, rho, beta, int(samples))
    samples = int(samples)
    systems = PhaseSystems(chain, rho)
    solver = _Solver(systems, beta, tol, int(max_iter), half=chain.mu == 1.0)
    j, n = systems.j, systems.n
    guess_stuck = guess is not None and guess.regime == "stuck"
    if guess is not None and guess_stuck:
        assert guess.state is not None
        if _admissible(systems, beta, float(guess.state[j])):
            return _stuck(systems, beta, float(guess.state[j]), samples, 0)
    if chain.mu == 1.0 and _admissible(systems, beta, 0.0):
        return _stuck(systems, beta, 0.0, samples, 0)
    if guess is not None and not guess_stuck:
        assert guess.state is not None
        start = guess.section, guess.state.astype(float)
    elif chain.mu == 1.0:
        start = _describing_guess(chain, rho, beta)
    else:
        start = (guess.section, guess.state.astype(float)) if guess is not None and \
            guess.state is not None else (0.0, np.zeros(2 * n))
        return _finish_march(solver, start, samples)
    done, section, z, period, residual = solver.newton(*start)
    if done:
        return _result(solver, section, z, period, residual, True, "newton", samples)
    return _finish_march(solver, (section, z), samples)


def _finish_march(solver: _Solver, start: tuple[float, NDArray[np.float64]],
                  samples: int) -> SteadyState:
    outcome, section, z, period, residual = solver.march(*start)
    if outcome == "stuck":
        return _stuck(solver.systems, solver.beta, float(z[solver.systems.j]), samples,
                      solver.evaluations)
    if period is None:
        period = solver.map(section, z)[2]
    return _result(solver, section, z, period, residual, outcome != "failed",
                   outcome if outcome != "failed" else "iteration", samples)
