"""sim.continuous: the continuous-motion boundary (Eq. A.3 corrected) against brute force: the
predicted orbit integrated through the Coulomb law (DOP853 with events), just below and just above
the boundary; and against the paper's Eq. (A.6) bound."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim.continuous import continuous_boundary
from sim.linear import frf, modes
from sim.model import Chain, ModelError, Structure, paper_structure
from sim.model_config import load_model_file

PRESETS = Path(__file__).resolve().parents[2] / "configs" / "paper"


def undamped_fig2(mu: float = 1.0) -> Chain:
    return Chain.from_structure(paper_structure(lam=4, gamma=5, alpha=0, c=0), driven=1,
                                contact=0, mu=mu)


def den_hartog(mu: float = 1.0) -> Chain:
    return Chain.from_structure(Structure.chain([1.0], [1.0], [0.0]), driven=0, contact=0, mu=mu)


def first_half_period(chain: Chain, rho: float, beta: float) -> tuple[bool, float, bool]:
    """Start on the predicted continuous orbit at a stop of m_j (theta = 0) and integrate the
    positive slip phase of Eq. (3) to theta = pi. Returns (x_j' > 0 inside (0, pi), x_j'(pi)
    relative to max x_j', whether m_j can leave the stop at all); continuous motion means
    (True, ~0, True). The orbit is the one of `sim.continuous` (it must exist: P real)."""
    j, d, n = chain.contact, chain.driven, chain.n
    m = modes(chain)
    x_h = frf(chain, [rho])[0].real
    w = m.frequencies / rho
    t = np.tan(np.pi * w / 2)
    u = float((m.shapes[j] ** 2 / rho**2) @ (t / w))
    v = x_h[j]
    p = np.sqrt(v**2 - beta**2 * u**2)
    cos0, sin0 = -beta * u / v, -p / v
    tau0 = np.arctan2(sin0, cos0)
    x0 = x_h * sin0
    v0 = x_h * cos0 + beta * m.shapes @ (m.shapes[j] * t / (rho**2 * w))
    assert abs(v0[j]) <= 1e-9 * np.abs(x_h).max()
    force_d = np.zeros(n)
    force_d[d] = 1.0
    m_inv = np.linalg.inv(rho**2 * chain.mass)

    def rhs(theta: float, y: np.ndarray) -> np.ndarray:
        load = np.sin(theta + tau0) * force_d - chain.stiffness @ y[:n]
        load[j] -= beta  # sliding in the positive direction
        return np.concatenate([y[n:], m_inv @ load])

    # the force on m_j other than friction at the stop must exceed the static level
    leaves = (np.sin(tau0) * force_d - chain.stiffness @ x0)[j] > chain.mu * beta
    sol = solve_ivp(rhs, (0, np.pi), np.concatenate([x0, v0]), method="DOP853",
                    dense_output=True, rtol=1e-12, atol=1e-14)
    theta = np.linspace(1e-3, np.pi - 1e-3, 20001)
    velocity = sol.sol(theta)[n + j]
    end = sol.y[n + j, -1] / np.abs(velocity).max()
    return bool(np.all(velocity > 0)), float(end), bool(leaves)


CASES = [  # (chain, rho): the boundary decided by the no-stop term (mu = 1) or by sticking
    (undamped_fig2(), 0.5), (undamped_fig2(), 0.83), (undamped_fig2(), 1.3),
    (undamped_fig2(), 2.0), (undamped_fig2(mu=3.0), 0.6), (undamped_fig2(mu=3.0), 1.6),
    (den_hartog(), 0.8), (den_hartog(), 1.5), (den_hartog(mu=2.0), 2.5),
]


@pytest.mark.parametrize(("chain", "rho"), CASES)
def test_boundary_against_the_integrated_orbit(chain: Chain, rho: float) -> None:
    beta_c = continuous_boundary(chain, [rho])[0]
    assert beta_c > 0
    moving, end, leaves = first_half_period(chain, rho, 0.99 * beta_c)
    assert moving and leaves and abs(end) < 1e-8
    moving, end, leaves = first_half_period(chain, rho, 1.01 * beta_c)
    assert not (moving and leaves)


def test_fig2b_points() -> None:
    """Fig. 2(c)-(d) at beta = 0.25: stick-slip at low rho, continuous at rho = 0.83."""
    chain = load_model_file(PRESETS / "fig2.yaml").safe
    low, mid = continuous_boundary(chain, [0.3, 0.83])
    assert low < 0.25 < mid


def test_mu_only_lowers_the_boundary() -> None:
    rho = np.linspace(0.2, 3, 57)
    one = continuous_boundary(undamped_fig2(), rho)
    three = continuous_boundary(undamped_fig2(3.0), rho)
    assert np.all(three <= one * (1 + 1e-12))
    assert np.any(three < 0.9 * one)


def test_paper_eq_A6_is_a_lower_bound() -> None:
    """Eq. (A.6) maximizes each modal term separately: S_paper >= S, so its boundary is lower."""
    chain = undamped_fig2()
    j = chain.contact
    m = modes(chain)
    theta = np.linspace(1e-4, np.pi - 1e-4, 20001)[:, None]
    for rho in [0.4, 0.83, 1.3, 2.0]:
        w = m.frequencies / rho
        t = np.tan(np.pi * w / 2)
        psi2 = m.shapes[j] ** 2 / rho**2
        g = (np.sin(w * theta) + t * (np.cos(theta) - np.cos(w * theta))) / w
        s_paper = float(psi2 @ np.abs(g / np.sin(theta)).max(axis=0))
        u = float(psi2 @ (t / w))
        v = frf(chain, [rho])[0, j].real
        paper = abs(v) / np.hypot(u, max(s_paper, chain.mu / (chain.mass[j, j] * rho**2)))
        assert paper <= continuous_boundary(chain, [rho])[0] * (1 + 1e-9)


def test_damping_is_ignored() -> None:
    damped = load_model_file(PRESETS / "fig2.yaml").safe
    rho = [0.5, 1.2]
    np.testing.assert_allclose(continuous_boundary(damped, rho),
                               continuous_boundary(undamped_fig2(), rho), rtol=1e-12)


@pytest.mark.parametrize(("call", "match"), [
    (lambda: continuous_boundary(undamped_fig2(), [0.0, 1.0]), r"rho: expected values > 0"),
    (lambda: continuous_boundary(undamped_fig2(), []), r"rho: expected a non-empty 1-D grid"),
    (lambda: continuous_boundary(undamped_fig2().frictionless(), [1.0]), r"contact: expected"),
    (lambda: continuous_boundary(replace(undamped_fig2(), mass=np.array([[5, 0.1], [0.1, 1]])),
                                 [1.0]), r"mass: expected no mass coupling of the contact DOF 1"),
])
def test_bad_input(call, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        call()
