"""sim.steady with a static level above the kinetic one (mu = 2): coexisting steady states, and the
rule for which one is returned (from rest: the transient's; with a guess: the guess's branch).

The chain is fig2 with ten times the damping and a damper to the ground (short transients). At
beta = 1 the fully-stuck state is possible where |holding force| <= mu beta = 2 (rho < ~0.72),
and there a stick-slip orbit coexists with it down to rho ~ 0.4 at least.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.linear import holding_force, stuck_frf
from sim.marching import march
from sim.model import Chain, paper_structure
from sim.steady import SteadyState, steady_state

DAMPED = Chain.from_structure(paper_structure(lam=4, gamma=5, alpha=0.5, c=0.1), driven=1,
                              contact=0, mu=2.0)
BETA = 1.0


def _continued(rho: list[float]) -> list[SteadyState]:
    out: list[SteadyState] = []
    guess = None
    for r in rho:
        guess = steady_state(DAMPED, r, BETA, guess=guess)
        out.append(guess)
    return out


def test_from_rest_the_contact_stays_stuck_where_it_can() -> None:
    """At rho = 0.5 the holding force from rest never reaches mu beta: stuck, as the solve_ivp
    reference from rest shows too."""
    assert 1.0 < abs(holding_force(DAMPED, [0.5])[0]) < 2.0  # above beta, below mu beta
    state = steady_state(DAMPED, 0.5, BETA)
    assert state.regime == "stuck"
    np.testing.assert_allclose(state.harmonic, stuck_frf(DAMPED, [0.5])[0], rtol=1e-12)
    reference = march(DAMPED, 0.5, BETA, tol=1e-9)
    assert reference.stuck_fraction == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(reference.harmonic, state.harmonic, rtol=1e-7)


def test_a_stick_slip_orbit_coexists_and_continuation_follows_it() -> None:
    """Continued down from the sliding resonance, the contact keeps slipping at rho = 0.5,
    where it could also stay stuck. The orbit is a genuine one: the independent solve_ivp
    integration started on it stays on it."""
    down = _continued([1.0, 0.9, 0.8, 0.7, 0.6, 0.55, 0.5])
    sliding = down[-1]
    assert sliding.converged and sliding.regime == "stick-slip"
    stuck = steady_state(DAMPED, 0.5, BETA)
    assert np.abs(sliding.harmonic - stuck.harmonic).max() > 0.1
    assert sliding.state is not None
    reference = march(DAMPED, 0.5, BETA, tol=1e-9, start=(sliding.section, sliding.state))
    assert reference.converged
    np.testing.assert_allclose(reference.harmonic, sliding.harmonic, rtol=1e-8)
    assert reference.stuck_fraction == pytest.approx(sliding.stuck_fraction, abs=1e-7)


def test_from_rest_a_breakaway_transient_ends_sliding() -> None:
    """At rho = 0.7 the stuck state is possible too, but from rest the transient breaks the
    contact loose and it keeps sliding: the solver agrees with solve_ivp from rest; continued
    up from a stuck low frequency, it stays stuck."""
    assert abs(holding_force(DAMPED, [0.7])[0]) < 2.0
    state = steady_state(DAMPED, 0.7, BETA)
    assert state.regime in ("continuous", "stick-slip")
    reference = march(DAMPED, 0.7, BETA, tol=1e-9)
    np.testing.assert_allclose(reference.harmonic, state.harmonic, rtol=1e-7)
    up = _continued([0.3, 0.4, 0.5, 0.6, 0.7])
    assert [s.regime for s in up] == ["stuck"] * 5


def test_a_stuck_guess_keeps_its_position_while_admissible() -> None:
    """A contact stuck away from rest (a static preload) stays there if the holding force with
    that preload stays within mu beta."""
    base = steady_state(DAMPED, 0.5, BETA)
    assert base.state is not None
    shifted = base.state.copy()
    shifted[0] = 0.05  # m1 stuck at x1 = 0.05, m2 offset by the static response
    guess = SteadyState(**{**base.__dict__, "state": shifted})
    kept = steady_state(DAMPED, 0.5, BETA, guess=guess, samples=8)
    assert kept.regime == "stuck" and kept.x is not None
    np.testing.assert_allclose(kept.x[:, 0], 0.05, rtol=0, atol=0)
    np.testing.assert_allclose(kept.harmonic, base.harmonic, rtol=1e-12)
