"""sim.steady against Den Hartog's closed-form steady state of the SDOF oscillator with Coulomb
friction (the force on the contact mass, j == d), without and with viscous damping."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sim.continuous
from sim.den_hartog import continuous_boundary, den_hartog, undamped_amplitude
from sim.model import Chain, ModelError, Structure, paper_structure
from sim.phases import PhaseSystems
from sim.piecewise import propagate
from sim.steady import steady_state


def oscillator(c: float, mu: float = 1.0) -> Chain:
    """m = k = 1, damper c (c = 2 zeta), friction and force on the one mass."""
    return Chain.from_structure(Structure.chain([1.0], [1.0], [c]), driven=0, contact=0, mu=mu)


@pytest.mark.parametrize(("rho", "beta"), [(0.6, 0.1), (0.6, 0.4), (0.9, 0.7), (1.3, 0.4),
                                           (2.0, 0.1), (3.0, 0.5)])
def test_derivation_reduces_to_den_hartogs_undamped_formula(rho: float, beta: float) -> None:
    """A = sqrt(V^2 - beta^2 U^2), V = 1/(1 - rho^2), U = sin(pi/rho)/(rho (1 + cos(pi/rho)))."""
    solution = den_hartog(rho, beta)
    assert solution is not None
    assert solution.amplitude == pytest.approx(undamped_amplitude(rho, beta), rel=1e-12)


CONTINUOUS = [(c, rho, beta) for c in (0.0, 0.1, 0.5)
              for rho, beta in ((0.6, 0.1), (0.9, 0.4), (1.3, 0.1), (1.3, 0.4), (2.0, 0.4))]


@pytest.mark.parametrize(("c", "rho", "beta"), CONTINUOUS)
def test_amplitude_phase_and_harmonic_match_the_closed_form(c: float, rho: float,
                                                            beta: float) -> None:
    exact = den_hartog(rho, beta, c)
    assert exact is not None and exact.continuous
    chain = oscillator(c)
    state = steady_state(chain, rho, beta, tol=1e-13)
    assert state.regime == "continuous" and state.stops_per_cycle == 2
    np.testing.assert_allclose(state.harmonic[0], exact.harmonic, rtol=1e-9)
    assert state.state is not None
    period = propagate(PhaseSystems(chain, rho), beta, state.section, state.state)
    stops = [ph.end for ph in period.phases[:-1]]  # the two velocity zeros
    assert len(stops) == 2
    for tau in stops:
        x, _ = period.sample(PhaseSystems(chain, rho), np.array([tau]))
        assert abs(x[0, 0]) == pytest.approx(exact.amplitude, rel=1e-10)
        lower = x[0, 0] < 0
        expected = exact.stop if lower else exact.stop + math.pi
        assert math.remainder(tau - expected, 2 * math.pi) == pytest.approx(0.0, abs=1e-10)


@pytest.mark.parametrize("c", [0.0, 0.1, 0.5])
@pytest.mark.parametrize("rho", [0.6, 0.9, 1.3, 2.0])
def test_boundary_of_continuous_motion(c: float, rho: float) -> None:
    """Just below the closed-form boundary the solver slides without stopping; just above it
    the mass sticks (the closed form's assumptions fail there)."""
    boundary = continuous_boundary(rho, c)
    assert 0.05 < boundary < 1.0
    below = steady_state(oscillator(c), rho, boundary * (1 - 1e-3))
    above = steady_state(oscillator(c), rho, boundary * (1 + 1e-3))
    assert below.regime == "continuous" and below.stick_phases == 0
    assert above.regime == "stick-slip" and above.stick_phases >= 2


@pytest.mark.parametrize("beta", [1.0, 1.5])
def test_contact_on_the_driven_mass_sticks_for_beta_at_least_one(beta: float) -> None:
    """j == d: the holding force is the applied force itself, |sin| <= 1 <= beta."""
    state = steady_state(oscillator(0.1), 0.8, beta, samples=16)
    assert state.regime == "stuck" and np.all(state.harmonic == 0)
    assert state.x is not None and np.all(state.x == 0)


def test_with_mu_above_one_the_stop_condition_uses_the_static_level() -> None:
    """At a stop the mass reverses only if A + sin(theta) > mu beta: between the mu = 1 and the
    mu = 2 limits the closed form is the motion for mu = 1 but not for mu = 2."""
    rho, c = 2.0, 0.1
    beta = 0.52  # between the boundaries 0.456 (mu = 2) and 0.581 (mu = 1)
    exact = den_hartog(rho, beta, c, mu=1.0)
    strict = den_hartog(rho, beta, c, mu=2.0)
    assert exact is not None and exact.continuous
    assert strict is not None and not strict.continuous
    assert steady_state(oscillator(c), rho, beta).regime == "continuous"
    assert steady_state(oscillator(c, mu=2.0), rho, beta).regime != "continuous"


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"rho": 0.0}, "rho: expected a finite value > 0"),
    ({"beta": -1.0}, "beta: expected a finite value >= 0"),
    ({"c": 2.0}, "c: expected a damping coefficient in"),
    ({"mu": 0.5}, "mu: expected a value >= 1"),
])
def test_closed_form_bad_input(kwargs: dict, message: str) -> None:
    args = {"rho": 1.0, "beta": 0.1, "c": 0.1, "mu": 1.0} | kwargs
    with pytest.raises(ModelError, match=message):
        den_hartog(**args)


@pytest.mark.parametrize("rho", [0.6, 0.9, 1.3, 2.0, 3.0])
def test_boundary_agrees_with_the_appendix_a_construction(rho: float) -> None:
    """Two derivations of the undamped SDOF boundary: this closed form and `sim.continuous`
    (Eq. A.3 with its missing square restored)."""
    appendix = sim.continuous.continuous_boundary(oscillator(0.0), [rho])[0]
    assert continuous_boundary(rho) == pytest.approx(appendix, rel=1e-6)


@pytest.mark.parametrize("rho", [0.3, 0.6, 0.9, 1.1, 1.5, 2.0])
def test_solver_regime_flips_at_the_appendix_a_boundary_of_a_2dof_chain(rho: float) -> None:
    """Undamped fig2 (j = 1, d = 2): continuous just below the Eq. (A.3) boundary, stick-slip
    just above it."""
    chain = Chain.from_structure(paper_structure(lam=4, gamma=5, alpha=0, c=0), driven=1,
                                 contact=0)
    boundary = sim.continuous.continuous_boundary(chain, [rho])[0]
    assert steady_state(chain, rho, boundary * (1 - 1e-3)).regime == "continuous"
    assert steady_state(chain, rho, boundary * (1 + 1e-3)).regime == "stick-slip"
