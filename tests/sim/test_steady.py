"""sim.steady: the linear limits, the regime against the linear breakaway criterion, the energy
balance, the closed-form first harmonic against quadrature, and bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss

from sim import shooting
from sim.linear import breakaway_frequencies, frf, holding_force, stuck_frf
from sim.model import Chain, ModelError, Structure
from sim.model_config import load_model_file
from sim.phases import PhaseSystems
from sim.piecewise import Period, propagate
from sim.steady import SteadyState, steady_state

FIG2 = load_model_file(Path(__file__).resolve().parents[2] / "configs/paper/fig2.yaml").safe
#: (rho, beta) of fig2 in every regime: stick-slip at low rho, continuous near both resonances,
#: stick-slip near breakaway at beta = 4, several stops per cycle at beta = 0.25, rho = 0.06.
POINTS = [(0.06, 0.25), (0.1, 0.25), (0.5, 1.0), (0.74, 0.25), (1.0, 1.0), (1.2, 0.5),
          (0.9, 4.0), (1.5, 0.25)]


def _period(chain: Chain, state: SteadyState) -> tuple[PhaseSystems, Period]:
    systems = PhaseSystems(chain, state.rho)
    assert state.state is not None
    return systems, propagate(systems, state.beta, state.section, state.state)


def _quadrature(systems: PhaseSystems, period: Period, integrand, nodes: int = 64):
    """Gauss-Legendre over each phase (smooth inside a phase) of integrand(tau, x, v)."""
    t, w = leggauss(nodes)
    total = 0.0
    for ph in period.phases:
        half = 0.5 * (ph.end - ph.start)
        tau = ph.start + half * (t + 1)
        x, v = period.sample(systems, tau)
        total = total + half * np.tensordot(w, integrand(tau, x, v), axes=(0, 0))
    return total


def _energy_imbalance(chain: Chain, state: SteadyState) -> float:
    """(input work - viscous loss - friction loss) / input work over one period."""
    systems, period = _period(chain, state)
    d, j, rho, beta = chain.driven, chain.contact, state.rho, state.beta
    work = _quadrature(systems, period, lambda t, x, v: np.sin(t) * v[:, d])
    viscous = _quadrature(systems, period,
                          lambda t, x, v: rho * np.einsum("ti,ij,tj->t", v, chain.damping, v))
    friction = _quadrature(systems, period, lambda t, x, v: beta * np.abs(v[:, j]))
    assert work > 0
    return float((work - viscous - friction) / work)


@pytest.mark.parametrize("rho", [0.3, 0.74, 1.0, 1.2, 2.0])
def test_beta_zero_is_the_frictionless_frf(rho: float) -> None:
    state = steady_state(FIG2, rho, 0.0, samples=16)
    np.testing.assert_allclose(state.harmonic, frf(FIG2, [rho])[0], rtol=1e-13)
    assert (state.regime, state.method, state.converged) == ("frictionless", "linear", True)
    assert state.x is not None
    np.testing.assert_allclose(state.x, np.imag(np.exp(1j * state.tau)[:, None]
                                                * state.harmonic), atol=1e-14)


@pytest.mark.parametrize("rho", [0.5, 0.9, 1.5])
def test_small_beta_tends_linearly_to_the_frictionless_frf(rho: float) -> None:
    exact = frf(FIG2, [rho])[0]
    errors = [np.abs(steady_state(FIG2, rho, b).harmonic - exact).max() / np.abs(exact).max()
              for b in (1e-4, 1e-5)]
    assert errors[0] < 2e-2
    assert 0.05 < errors[1] / errors[0] < 0.2  # first order in beta


@pytest.mark.parametrize(("rho", "beta"), [(0.3, 2.0), (1.5, 1.0), (2.4, 0.25), (1.0, 150.0)])
def test_beyond_the_stuck_condition_is_the_fully_stuck_frf(rho: float, beta: float) -> None:
    assert abs(holding_force(FIG2, [rho])[0]) < beta
    state = steady_state(FIG2, rho, beta, samples=32)
    assert (state.regime, state.stuck_fraction, state.stops_per_cycle) == ("stuck", 1.0, 0)
    np.testing.assert_allclose(state.harmonic, stuck_frf(FIG2, [rho])[0], rtol=1e-12,
                               atol=1e-15)
    assert state.x is not None and np.all(state.x[:, 0] == 0.0)


CONFIG_2 = load_model_file(Path(__file__).resolve().parents[2]
                           / "configs/paper/damping-2.yaml").damaged  # j = 2, d = 1


@pytest.mark.parametrize("beta", [0.5, 2.0, 4.0])
@pytest.mark.parametrize("chain", [FIG2, CONFIG_2], ids=["fig2", "damping-2-damaged"])
def test_regime_follows_the_linear_breakaway_criterion(chain: Chain, beta: float) -> None:
    """mu = 1: fully stuck exactly where |holding force| <= beta (the solution is unique)."""
    rho = np.linspace(0.05, 3.0, 60)
    hold = np.abs(holding_force(chain, rho))
    for r, h in zip(rho, hold, strict=True):
        if abs(h - beta) < 1e-6 * beta:
            continue
        state = steady_state(chain, float(r), beta)
        assert state.converged
        assert (state.regime == "stuck") == (h <= beta), (r, h, state.regime)


@pytest.mark.parametrize("beta", [2.0, 4.0])
def test_stuck_fraction_tends_to_one_at_the_breakaway_frequencies(beta: float) -> None:
    for rho_b in breakaway_frequencies(FIG2, beta):
        inside = [steady_state(FIG2, rho_b * f, beta) for f in (1 - 1e-4, 1 + 1e-4)]
        regimes = sorted(s.regime for s in inside)
        assert regimes == ["stick-slip", "stuck"], (rho_b, regimes)
        sliding = next(s for s in inside if s.regime == "stick-slip")
        assert sliding.stuck_fraction > 0.9


@pytest.mark.parametrize(("rho", "beta"), POINTS)
def test_energy_balance_over_a_period(rho: float, beta: float) -> None:
    """integral sin(tau) x_d' = rho integral x'^T C x' + beta integral |x_j'| (per period), to
    the solver's precision (the imbalance is the periodicity residual times the stored energy
    over the loss per period, ~100 near resonance, hence tol = 1e-13)."""
    state = steady_state(FIG2, rho, beta, tol=1e-13)
    assert state.converged and state.regime != "stuck"
    assert abs(_energy_imbalance(FIG2, state)) <= 1e-11


@pytest.mark.parametrize(("rho", "beta"), POINTS)
def test_harmonic_and_samples_agree_with_quadrature(rho: float, beta: float) -> None:
    state = steady_state(FIG2, rho, beta, samples=64)
    systems, period = _period(FIG2, state)
    integral = _quadrature(systems, period, lambda t, x, v: x * np.exp(-1j * t)[:, None])
    np.testing.assert_allclose(state.harmonic, 1j / math.pi * integral,
                               rtol=1e-10, atol=1e-12 * np.abs(state.harmonic).max())
    assert state.x is not None and state.v is not None and state.tau is not None
    x, v = period.sample(systems, state.tau)
    np.testing.assert_allclose(state.x, x, atol=1e-9 * np.abs(x).max())
    np.testing.assert_allclose(state.v, v, atol=1e-9 * np.abs(v).max())


@pytest.mark.parametrize(("rho", "beta"), POINTS)
def test_orbit_is_periodic_and_symmetric(rho: float, beta: float) -> None:
    """z(tau + 2 pi) = z(tau) over a full period (no symmetry assumed in the check) and
    z(tau + pi) = -z(tau), as Eq. (3) implies for the unique orbit of mu = 1."""
    state = steady_state(FIG2, rho, beta, samples=200)
    _, period = _period(FIG2, state)
    assert state.state is not None
    assert np.abs(period.end_state - state.state).max() <= 1e-9 * np.abs(state.state).max()
    assert state.x is not None
    np.testing.assert_allclose(state.x[100:], -state.x[:100], atol=1e-9 * np.abs(state.x).max())
    assert state.stops_per_cycle == period.stops() and state.stops_per_cycle % 2 == 0


def test_continuous_and_stick_slip_are_told_apart() -> None:
    continuous = steady_state(FIG2, 0.74, 0.25)
    assert (continuous.regime, continuous.stops_per_cycle, continuous.stick_phases,
            continuous.stuck_fraction) == ("continuous", 2, 0, 0.0)
    stick_slip = steady_state(FIG2, 0.5, 1.0)
    assert (stick_slip.regime, stick_slip.stops_per_cycle, stick_slip.stick_phases) == \
        ("stick-slip", 2, 2)
    assert 0.1 < stick_slip.stuck_fraction < 0.9
    humps = steady_state(FIG2, 0.06, 0.25)
    assert humps.regime == "stick-slip" and humps.stops_per_cycle >= 4


def test_continuation_from_a_guess_gives_the_same_point() -> None:
    previous = steady_state(FIG2, 0.70, 0.5)
    continued = steady_state(FIG2, 0.72, 0.5, guess=previous)
    fresh = steady_state(FIG2, 0.72, 0.5)
    assert continued.converged and continued.method == "newton"
    np.testing.assert_allclose(continued.harmonic, fresh.harmonic, rtol=1e-8)


def test_no_contact_is_frictionless() -> None:
    chain = FIG2.frictionless()
    state = steady_state(chain, 0.9, 2.0)
    assert (state.regime, state.stops_per_cycle) == ("frictionless", 0)
    np.testing.assert_allclose(state.harmonic, frf(chain, [0.9])[0], rtol=1e-13)


def test_non_convergence_is_flagged_not_returned(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(shooting, "_ANDERSON_STEPS", 3)  # one Newton step, three accelerated
    state = steady_state(FIG2, 0.06, 0.25, tol=1e-14, max_iter=1)
    assert not state.converged
    assert state.residual > 1e-300
    assert np.all(np.isnan(state.harmonic))


@pytest.mark.parametrize(("rho", "beta"), [(0.4, 0.3), (1.1, 0.3), (0.8, 1.0)])
def test_a_three_dof_chain_with_the_contact_in_the_middle(rho: float, beta: float) -> None:
    """j != d, n = 3: contact on the middle mass, force on the last one."""
    chain = Chain.from_structure(Structure.chain([1.0, 0.5, 2.0], [2.0, 1.0, 1.5],
                                                 [0.05, 0.02, 0.03]), driven=2, contact=1)
    state = steady_state(chain, rho, beta, tol=1e-13)
    assert state.converged and state.regime in ("continuous", "stick-slip")
    assert abs(_energy_imbalance(chain, state)) <= 1e-11


BAD = [
    ({"rho": 0.0}, "rho: expected a finite frequency ratio > 0"),
    ({"rho": -1.0}, "rho: expected a finite frequency ratio > 0"),
    ({"rho": math.nan}, "rho: expected a finite frequency ratio > 0"),
    ({"rho": math.inf}, "rho: expected a finite frequency ratio > 0"),
    ({"beta": -0.1}, "beta: expected a finite friction ratio >= 0"),
    ({"beta": math.nan}, "beta: expected a finite friction ratio >= 0"),
    ({"samples": -1}, "samples: expected an integer >= 0"),
    ({"samples": 2.5}, "samples: expected an integer >= 0"),
    ({"tol": 0.0}, "tol: expected a finite tolerance > 0"),
    ({"max_iter": 0}, "max_iter: expected an integer >= 1"),
]


@pytest.mark.parametrize(("change", "message"), BAD)
def test_bad_input_names_the_parameter(change: dict, message: str) -> None:
    args = {"rho": 1.0, "beta": 0.5} | change
    rho, beta = args.pop("rho"), args.pop("beta")
    with pytest.raises(ModelError, match=message):
        steady_state(FIG2, rho, beta, **args)


def test_bad_guess_and_ungrounded_chain() -> None:
    other = steady_state(Chain.from_structure(Structure.chain([1.0], [1.0], [0.1]), driven=0,
                                              contact=0), 1.0, 0.2)
    with pytest.raises(ModelError, match=r"guess: expected a SteadyState of a chain with 2 DOFs"):
        steady_state(FIG2, 1.0, 0.5, guess=other)
    free = Chain.from_structure(Structure.chain([1.0, 1.0], [0.0, 1.0], [0.0, 0.1]), driven=1,
                                contact=0)
    with pytest.raises(ModelError, match="stiffness: expected a positive definite matrix"):
        steady_state(free, 1.0, 0.5)


@pytest.mark.parametrize("beta", [0.0, 0.3])
def test_undamped_chain_at_its_natural_frequency_is_refused(beta: float) -> None:
    """No damping and rho at a natural frequency: no harmonic particular solution exists."""
    undamped = Chain.from_structure(Structure.chain([1.0], [1.0], [0.0]), driven=0, contact=0)
    with pytest.raises(ModelError, match="rho: expected a frequency ratio away from an undamped"):
        steady_state(undamped, 1.0, beta)
