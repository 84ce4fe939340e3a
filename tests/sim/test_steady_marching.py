"""sim.steady against sim.marching: solve_ivp (DOP853) with stick/slip events from rest until the
first harmonic settles, an independent integration that shares no code with the exact solver.

A fig2-like chain with ten times the damping (and a damper to the ground) keeps the transients
short; run to a settling tolerance of 1e-9 per period, the two agree to ~1e-10.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.marching import march
from sim.model import Chain, ModelError, Structure, paper_structure
from sim.steady import steady_state

DAMPED = Chain.from_structure(paper_structure(lam=4, gamma=5, alpha=0.5, c=0.1), driven=1,
                              contact=0)


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize(("rho", "beta"), [(0.5, 1.0), (0.9, 4.0), (0.1, 0.25)])
def test_stick_slip_points_agree_with_time_marching(rho: float, beta: float) -> None:
    exact = steady_state(DAMPED, rho, beta, tol=1e-13)
    assert exact.regime == "stick-slip"
    reference = march(DAMPED, rho, beta, tol=1e-9)
    assert reference.converged
    assert _relative(reference.harmonic, exact.harmonic) < 1e-8
    assert reference.stuck_fraction == pytest.approx(exact.stuck_fraction, abs=1e-7)


def test_continuous_point_agrees_with_time_marching() -> None:
    exact = steady_state(DAMPED, 1.5, 0.25, tol=1e-13)
    assert exact.regime == "continuous"
    reference = march(DAMPED, 1.5, 0.25, tol=1e-7)
    assert reference.converged and reference.stuck_fraction == 0.0
    assert _relative(reference.harmonic, exact.harmonic) < 1e-5


def test_contact_on_the_driven_mass_agrees_with_time_marching() -> None:
    chain = Chain.from_structure(Structure.chain([1.0], [1.0], [0.2]), driven=0, contact=0)
    exact = steady_state(chain, 0.6, 0.6, tol=1e-13)
    assert exact.regime == "stick-slip"
    reference = march(chain, 0.6, 0.6, tol=1e-9)
    assert _relative(reference.harmonic, exact.harmonic) < 1e-8
    assert reference.stuck_fraction == pytest.approx(exact.stuck_fraction, abs=1e-7)


@pytest.mark.parametrize(("rho", "beta", "message"), [
    (0.0, 1.0, "rho: expected a finite frequency ratio > 0"),
    (1.0, 0.0, "beta: expected a finite friction ratio > 0"),
])
def test_reference_bad_input(rho: float, beta: float, message: str) -> None:
    with pytest.raises(ModelError, match=message):
        march(DAMPED, rho, beta)
    with pytest.raises(ModelError, match="contact: expected a contact DOF"):
        march(DAMPED.frictionless(), 1.0, 1.0)
