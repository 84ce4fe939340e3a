"""The exact periodic steady state of the paper's chain under sin(tau) with one Coulomb contact.

Equation (3) in the non-dimensional form of `sim.model`,

    rho^2 M x'' + rho C x' + K x + beta f e_j = sin(tau) e_d,

with f = sgn(x_j') while m_j slides and |beta f| <= mu beta while it sticks. No regularized
friction law: every stick and slip phase is solved in closed form and every event located on that
solution (`sim.piecewise`); the periodic orbit is a fixed point of the section map, found by
Newton's method with the exact Jacobian and, where that stalls near a grazing orbit, by
Anderson-accelerated iteration (`sim.shooting`).

Which orbit is returned (solutions can coexist only for mu > 1):

- mu = 1: the friction law is monotone, so the difference of two solutions loses energy and the
  periodic response is unique, up to the position where a fully stuck contact rests (which does
  not change the first harmonic); being unique it is symmetric, z(tau + pi) = -z(tau), and the
  half-period map is used. If the fully-stuck state is possible (holding-force amplitude
  <= beta, as `sim.linear.stuck_possible`) it is returned with m_j at its rest position (or at
  the guess's position, if that is admissible); otherwise the solvers start from `guess` or,
  without one, from the describing-function (equivalent viscous) estimate. "From rest" and
  "continued" then give the same orbit.
- mu > 1: `guess=None` returns the orbit reached from rest (z = 0 at tau = 0): the period map is
  marched exactly from rest until the stick/slip pattern repeats twice, then polished by Newton
  (or Anderson) from there; a start that stays stuck is certified once the holding force cannot
  reach mu beta any more. The polish assumes the transient stays in the basin it is in when
  its pattern settles; a lightly damped transient that changes regime later (a beat that lets
  the contact stick again after many periods) is not followed. With a `guess` the solution is
  continued from it (its stick position or its orbit), and if that branch ends there, the march
  starts from the guess's state: what a slow frequency sweep shows.

`residual` is max|G(z) - z| / max|z| with z = (x, x') at the section tau_s and G the section map
(the half-period map -z(tau_s + pi) for mu = 1, the period map otherwise); 0 for a linear
solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim.model import Chain, ModelError
from sim.phases import TWO_PI, PhaseSystems
from sim.piecewise import EventLimitError
from sim.shooting import Outcome, Shooting

__all__ = ["SteadyState", "steady_state"]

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
    Not converged: `converged` False, `method` "failed" and `harmonic` NaN. `method`: "linear"
    (closed form: frictionless or fully stuck), "newton", "anderson" (accelerated iteration) or
    "iteration" (time marching converged on its own). `tau`, `x`, `v` (x' = dx/dtau):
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
    try:
        amplitude = np.linalg.solve(dynamic, np.eye(chain.n)[chain.driven].astype(complex))
    except np.linalg.LinAlgError:
        raise ModelError(f"rho: expected a frequency ratio away from an undamped natural "
                         f"frequency, got {rho!r}") from None
    moving = chain.contact is not None and abs(amplitude[chain.contact]) > 0
    tau = _tau_grid(samples)
    x = v = None
    if tau is not None:
        phasor = np.exp(1j * tau)[:, None] * amplitude
        x, v = phasor.imag, phasor.real
    return SteadyState(rho, beta, amplitude, "frictionless", 2 if moving else 0, 0, 0.0, 0.0,
                       True, 0, "linear", tau, x, v, 0.0,
                       np.concatenate([amplitude.imag, amplitude.real]))


def _describing_guess(chain: Chain, rho: float, beta: float) -> tuple[float, NDArray[np.float64]]:
    """Section and state of the equivalent-viscous estimate: the first harmonic of the friction
    force, (4 beta / pi) per unit |X_j| of velocity amplitude (continuous sliding)."""
    j = chain.contact
    assert j is not None
    dynamic = chain.stiffness - rho**2 * chain.mass + 1j * rho * chain.damping
    eye = np.eye(chain.n)
    try:
        frictionless = np.linalg.solve(dynamic, eye[chain.driven].astype(complex))
        column = np.linalg.solve(dynamic, eye[j].astype(complex))
    except np.linalg.LinAlgError:
        raise ModelError(f"rho: expected a frequency ratio away from an undamped natural "
                         f"frequency, got {rho!r}") from None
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
    n = systems.n
    tau = _tau_grid(samples)
    x = v = None
    if tau is not None:
        z = systems.stuck_states(tau, x_stuck)
        x, v = z[:, :n], z[:, n:]
    return SteadyState(systems.rho, beta, systems.stuck_harmonic(), "stuck", 0, 1, 1.0, 0.0, True,
                       iterations, "linear", tau, x, v, 0.0,
                       systems.stuck_states(np.zeros(1), x_stuck)[0])


def _admissible(systems: PhaseSystems, beta: float, x_stuck: float) -> bool:
    """Whether m_j can stay stuck at `x_stuck` for ever (steady holding force within mu beta)."""
    return (systems.stuck_amplitude() + abs(systems.hold_static * x_stuck)
            <= systems.mu * beta)


def _result(shooting: Shooting, outcome: Outcome, samples: int) -> SteadyState:
    s, period = shooting.systems, outcome.period
    stick = period.stick_phases(_MIN_STICK)
    regime = "stick-slip" if stick else "continuous"
    converged = outcome.converged
    harmonic = period.harmonic(s) if converged else np.full(s.n, np.nan + 1j * np.nan)
    tau = _tau_grid(samples)
    x = v = None
    if tau is not None:
        x, v = period.sample(s, tau)
    return SteadyState(s.rho, shooting.beta, harmonic, regime, period.stops(), stick,
                       period.stuck_time() / TWO_PI, outcome.residual, converged,
                       shooting.evaluations, outcome.method if converged else "failed", tau, x,
                       v, outcome.section, outcome.z.copy())


def steady_state(chain: Chain, rho: float, beta: float, *, guess: SteadyState | None = None,
                 samples: int = 0, tol: float = 1e-10, max_iter: int = 50) -> SteadyState:
    """The periodic steady state at frequency ratio `rho` and friction ratio `beta`.

    `guess`: None starts from rest (see the module for what that means for mu = 1 and mu > 1), a
    SteadyState (of this chain, any rho and beta) continues from its orbit. `samples`: points of
    the orbit to return over one period. `tol`: on the periodicity residual. `max_iter`: Newton
    iterations per attempt (`iterations` counts every evaluation of the section map). A point
    that does not converge comes back with `converged=False`, `method="failed"` and a NaN
    `harmonic`.
    """
    _check_inputs(chain, rho, beta, samples, tol, max_iter, guess)
    rho, beta, samples = float(rho), float(beta), int(samples)
    if chain.contact is None or beta == 0.0:
        return _linear(chain, rho, beta, samples)
    systems = PhaseSystems(chain, rho)
    unique = chain.mu == 1.0
    shooting = Shooting(systems, beta, tol, int(max_iter), half=unique)
    j = systems.j
    if guess is not None and guess.regime == "stuck":
        assert guess.state is not None
        if _admissible(systems, beta, float(guess.state[j])):
            return _stuck(systems, beta, float(guess.state[j]), samples, 0)
    if unique and _admissible(systems, beta, 0.0):
        return _stuck(systems, beta, 0.0, samples, 0)
    if guess is not None:
        assert guess.state is not None
        start = guess.section, guess.state.astype(float)
    elif unique:
        start = _describing_guess(chain, rho, beta)
    else:
        start = 0.0, np.zeros(2 * systems.n)
    try:
        if unique:
            outcome = shooting.solve(*start)
        else:
            outcome = shooting.solve(*start) if guess is not None and guess.regime != "stuck" \
                else None
            if outcome is None or not outcome.converged:
                outcome = shooting.march(*start)
    except EventLimitError:  # chattering: reported, not raised, so that a sweep goes on
        nan = np.full(systems.n, np.nan + 1j * np.nan)
        return SteadyState(rho, beta, nan, "stick-slip", 0, 0, math.nan, math.inf, False,
                           shooting.evaluations, "failed", section=start[0],
                           state=start[1].copy())
    if outcome.method == "stuck":
        return _stuck(systems, beta, float(outcome.z[j]), samples, shooting.evaluations)
    if outcome.converged and TWO_PI - outcome.period.stuck_time() <= _MIN_STICK:
        # a fixed point whose slip phases have no length (a contact stuck all along): the
        # fully-stuck orbit at that position
        rest = max((ph for ph in outcome.period.phases if ph.mode == 0),
                   key=lambda ph: ph.end - ph.start)
        return _stuck(systems, beta, rest.p, samples, shooting.evaluations)
    return _result(shooting, outcome, samples)
