"""sim.linear: modes, FRFs, holding force, breakaway frequencies and beta_lim against closed forms,
a second method (modal superposition, time integration, receptances) and brute force."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from sim.linear import (
    beta_lim,
    breakaway_frequencies,
    frf,
    holding_force,
    modes,
    paper_beta_lim,
    paper_breakaway,
    regime_map,
    stuck_frf,
    stuck_possible,
)
from sim.model import Chain, ModelError, Structure, paper_structure
from sim.model_config import load_model_file

PRESETS = Path(__file__).resolve().parents[2] / "configs" / "paper"
XI_FIG2 = 0.005


def preset(name: str):
    return load_model_file(PRESETS / f"{name}.yaml")


def fig2(mu: float = 1.0) -> Chain:
    """Fig. 2: lambda = 4, gamma = 5, alpha = 0, xi* = 0.005, contact on m1, force on m2."""
    s = paper_structure(lam=4, gamma=5, alpha=0, c=2 * XI_FIG2)
    return Chain.from_structure(s, driven=1, contact=0, mu=mu)


def sdof(m: float, k: float, c: float, contact: int | None = None, mu: float = 1.0) -> Chain:
    return Chain.from_structure(Structure.chain([m], [k], [c]), driven=0, contact=contact, mu=mu)


def proportional_chain() -> Chain:
    """3-DOF chain with C = a M + b K (classical damping: modal formulas are exact)."""
    s = Structure.chain([1.0, 2.0, 0.5], [3.0, 1.5, 2.0], [0.0, 0.0, 0.0])
    m, k, _ = s.matrices()
    return Chain(m, k, 0.02 * m + 0.01 * k, driven=2, contact=0)


def exact_fig2_breakaway(xi: float, level: float) -> np.ndarray:
    """|H| = mu beta = L for fig2, H = -(1 + 2 i xi rho) / (1 - rho^2 + 2 i xi rho), solved for rho:
    rho^4 - 2 a rho^2 + (1 - 1/L^2) = 0 with a = 1 - 2 xi^2 (1 - 1/L^2) (derived by hand)."""
    e = 1 - 1 / level**2
    a = 1 - 2 * xi**2 * e
    root = np.sqrt(a**2 - e)
    return np.sqrt([a - root, a + root]) if e > 0 else np.sqrt([a + root])


def exact_fig2_beta_lim(xi: float) -> float:
    """max over u = rho^2 of (1 + b u) / ((1 - u)^2 + b u), b = 4 xi^2: d/du = 0 gives
    b u^2 + 2 u - 2 = 0, u* = 2 / (1 + sqrt(1 + 2 b)) (derived by hand)."""
    b = 4 * xi**2
    u = 2 / (1 + np.sqrt(1 + 2 * b))
    return float(np.sqrt((1 + b * u) / ((1 - u) ** 2 + b * u)))


# ---------------------------------------------------------------------------------------- modes

@pytest.mark.parametrize(("lam", "gamma"), [(4, 5), (0.1, 0.1), (10, 10), (0.1, 10), (3, 0.2)])
def test_modes_match_eq9_and_eqA1(lam: float, gamma: float) -> None:
    chain = Chain.from_structure(paper_structure(lam=lam, gamma=gamma, alpha=1, c=0.01), driven=1)
    got = modes(chain)
    p = gamma + lam + 1
    # Eq. (9) times rho: omega_i = rho * Omegabar_i
    omega = np.sqrt((p + np.array([-1, 1]) * np.sqrt(p**2 - 4 * gamma * lam)) / (2 * gamma))
    assert_allclose(got.frequencies, omega, rtol=1e-12)
    # Eq. (A.1)-(A.2) without the 1/rho: the paper's M of Eq. (4) carries rho^2, ours does not
    phi = 1 / (1 - omega**2)
    assert_allclose(got.shapes, np.array([np.ones(2), phi]) / np.sqrt(gamma + phi**2),
                    rtol=1e-10, atol=1e-12)


def test_modes_shapes_are_mass_normalized_and_stiffness_orthogonal() -> None:
    chain = preset("connectivity-1").damaged
    got = modes(chain)
    assert_allclose(got.shapes.T @ chain.mass @ got.shapes, np.eye(3), atol=1e-12)
    assert_allclose(got.shapes.T @ chain.stiffness @ got.shapes, np.diag(got.frequencies**2),
                    atol=1e-12)
    assert np.all(np.diff(got.frequencies) > 0)


@pytest.mark.parametrize(("m", "k", "c"), [(1, 1, 0.01), (2, 8, 0.4), (0.5, 3, 1.5), (3, 2, 0)])
def test_modes_sdof_closed_form(m: float, k: float, c: float) -> None:
    got = modes(sdof(m, k, c))
    assert_allclose(got.frequencies, [np.sqrt(k / m)], rtol=1e-13)
    assert_allclose(got.damping_ratios, [c / (2 * np.sqrt(k * m))], rtol=1e-12, atol=1e-14)
    assert_allclose(got.shapes, [[1 / np.sqrt(m)]], rtol=1e-13)


def test_modes_overdamped_sdof_reports_one() -> None:
    assert_allclose(modes(sdof(1, 1, 3)).damping_ratios, [1.0], rtol=1e-12)


def test_modes_proportional_damping_closed_form() -> None:
    chain = proportional_chain()
    got = modes(chain)
    w = got.frequencies
    assert_allclose(got.damping_ratios, 0.02 / (2 * w) + 0.01 * w / 2, rtol=1e-10)


# Printed modal damping ratios (%) with the tolerance of their rounding (half a unit of the last
# printed digit) unless noted. (preset, condition, fully stuck?, mode index, printed %, tolerance)
PRINTED_DAMPING = [
    ("connectivity-1", "safe", False, 0, 3.8, 0.05),     # Table B.1, Mode 1 safe
    ("connectivity-1", "safe", False, 1, 5.8, 0.05),     # Mode 2 safe
    ("connectivity-1", "damaged", False, 0, 3.8, 0.05),  # Mode 1 damaged
    ("connectivity-1", "damaged", False, 2, 5.7, 0.05),  # Mode 2 damaged (the DIM is index 1)
    ("connectivity-1", "safe", True, 0, 0.52, 0.005),    # xi* safe
    ("connectivity-1", "damaged", True, 0, 0.48, 0.005),  # xi* damaged, Mode 1
    # Appendix B.2 prints 5.8 %; the 2 pi reading gives c (1 + alpha) / (2 sqrt(gamma (1 + lambda)))
    # = 5.52 % (the literal reading 35 %): accepted within 0.3 points, see the preset's `reading`.
    ("connectivity-2", "safe", True, 0, 5.8, 0.3),
    ("connectivity-2", "damaged", True, 0, 0.05, 0.005),  # the DIM of the stuck system, "0.05 %"
    ("damping-2", "safe", True, 0, 5.0, 0.5),             # Appendix B.3, "5 %"
    ("damping-2", "damaged", True, 0, 2.0, 0.5),          # "2 %"
]


@pytest.mark.parametrize(("name", "condition", "stuck", "mode", "printed", "tol"), PRINTED_DAMPING)
def test_preset_damping_ratios_match_the_paper(name: str, condition: str, stuck: bool, mode: int,
                                               printed: float, tol: float) -> None:
    chain = getattr(preset(name), condition)
    got = modes(chain.stuck() if stuck else chain).damping_ratios[mode] * 100
    assert abs(got - printed) <= tol, f"{name} {condition}: {got:.3f} % vs printed {printed} %"


def test_connectivity_damage_leaves_mode_1_nearly_unchanged() -> None:
    model = preset("connectivity-1")
    safe, damaged = modes(model.safe), modes(model.damaged)
    assert abs(damaged.frequencies[0] / safe.frequencies[0] - 1) < 5e-3  # "no variation"
    assert abs(damaged.damping_ratios[0] - safe.damping_ratios[0]) < 5e-4
    # Mode 2 moves by "a few percent" at most; the DIM falls between the safe modes
    assert 1e-3 < abs(damaged.frequencies[2] / safe.frequencies[1] - 1) < 0.05
    assert safe.frequencies[0] < damaged.frequencies[1] < safe.frequencies[1]
    # the stuck frequency of configuration 1 is 1 / sqrt(1 + delta) (Eq. 10 with m2 = m (1 + delta))
    assert_allclose(modes(model.safe.stuck()).frequencies, [1 / np.sqrt(1.15)], rtol=1e-13)


def test_connectivity_2_stuck_modes_are_uncoupled() -> None:
    """Appendix B.2: masses 1 and 3 are separated by the wall; Mode 1 keeps sqrt((lambda+1)/gamma)
    and its damping, the DIM is the SDOF sqrt(nu / delta), the modal matrix is diagonal."""
    model = preset("connectivity-2")
    safe, damaged = modes(model.safe.stuck()), modes(model.damaged.stuck())
    assert_allclose(safe.frequencies, [np.sqrt(1.1 / 0.1)], rtol=1e-13)
    assert_allclose(damaged.frequencies, [np.sqrt(0.5 / 0.15), np.sqrt(1.1 / 0.1)], rtol=1e-13)
    assert_allclose(damaged.damping_ratios[1], safe.damping_ratios[0], rtol=1e-12)
    # stuck DOFs (x1, x3); the DIM (x3 alone) is the lower mode
    assert_allclose(damaged.shapes, [[0, 1 / np.sqrt(0.1)], [1 / np.sqrt(0.15), 0]], atol=1e-12)


@pytest.mark.parametrize("name", ["damping-1", "damping-2"])
def test_damping_reduction_keeps_frequencies_and_shapes(name: str) -> None:
    model = preset(name)
    safe, damaged = modes(model.safe), modes(model.damaged)
    assert_allclose(damaged.frequencies, safe.frequencies, rtol=1e-14)
    assert_allclose(damaged.shapes, safe.shapes, atol=1e-14)
    assert np.all(damaged.damping_ratios < safe.damping_ratios)


def test_damping_reduction_config_1_does_not_reach_the_stuck_system() -> None:
    model = preset("damping-1")
    assert_allclose(modes(model.damaged.stuck()).damping_ratios,
                    modes(model.safe.stuck()).damping_ratios, rtol=1e-13)
    model_2 = preset("damping-2")
    assert (modes(model_2.damaged.stuck()).damping_ratios[0]
            < 0.5 * modes(model_2.safe.stuck()).damping_ratios[0])


# ------------------------------------------------------------------------------------------ frf

def test_frf_equals_modal_superposition_for_proportional_damping() -> None:
    chain = proportional_chain()
    m = modes(chain)
    rho = np.linspace(0.0, 3.0, 301)
    w, xi, phi = m.frequencies, m.damping_ratios, m.shapes
    denominators = w[None, :] ** 2 - rho[:, None] ** 2 + 2j * xi * w * rho[:, None]
    expected = (phi[chain.driven] / denominators) @ phi.T
    assert_allclose(frf(chain, rho), expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(("name", "rho"), [("fig2", 0.6), ("fig2", 1.1), ("damping-2", 0.9),
                                           ("connectivity-1", 2.5)])
def test_frf_is_the_periodic_solution_of_the_ode(name: str, rho: float) -> None:
    """Started on xbar(0) = Im X, xbar'(0) = Re X, Eq. (3) without friction (integrated by
    DOP853) stays on Im(X e^{i tau}); a wrong X would excite a free vibration."""
    chain = preset(name).damaged or preset(name).safe
    x = frf(chain, [rho])[0]
    n = chain.n
    m_inv = np.linalg.inv(rho**2 * chain.mass)
    force = np.zeros(n)
    force[chain.driven] = 1.0

    def rhs(tau: float, y: np.ndarray) -> np.ndarray:
        pos, vel = y[:n], y[n:]
        acc = m_inv @ (np.sin(tau) * force - rho * chain.damping @ vel - chain.stiffness @ pos)
        return np.concatenate([vel, acc])

    tau = np.linspace(0, 4 * np.pi, 50)
    sol = solve_ivp(rhs, (0, tau[-1]), np.concatenate([x.imag, x.real]), method="DOP853",
                    t_eval=tau, rtol=1e-12, atol=1e-13)
    expected = np.imag(x[:, None] * np.exp(1j * tau[None, :]))
    assert np.abs(sol.y[:n] - expected).max() < 1e-8 * np.abs(x).max()


def test_frf_static_limits_eqA7_and_stuck() -> None:
    """Eq. (A.7) at beta = 0: x1 = 1/lambda, x2 = (1 + lambda)/lambda; fully stuck x2*(0) = 1."""
    assert_allclose(frf(fig2(), 0.0), [[0.25, 1.25]], rtol=1e-14)
    assert_allclose(stuck_frf(fig2(), 0.0), [[0.0, 1.0]], rtol=1e-14, atol=0)
    assert_allclose(frf(fig2(), [1e-4]), [[0.25, 1.25]], rtol=1e-6)


def test_frf_is_reciprocal() -> None:
    """Maxwell: the response of DOF a to a force on b equals that of b to a force on a."""
    chain = preset("connectivity-2").damaged
    rho = np.linspace(0.1, 4, 50)
    for a in range(3):
        for b in range(3):
            assert_allclose(frf(replace(chain, driven=b), rho)[:, a],
                            frf(replace(chain, driven=a), rho)[:, b], rtol=1e-11, atol=1e-14)


def test_stuck_frf_maps_the_stuck_chain_back() -> None:
    chain = preset("connectivity-1").damaged
    rho = np.linspace(0, 3, 31)
    got = stuck_frf(chain, rho)
    assert np.all(got[:, 0] == 0)
    assert_allclose(got[:, 1:], frf(chain.stuck(), rho), rtol=0, atol=0)
    # fig2: X2* = 1 / (1 - rho^2 + 2 i xi* rho)
    assert_allclose(stuck_frf(fig2(), rho)[:, 1], 1 / (1 - rho**2 + 2j * XI_FIG2 * rho),
                    rtol=1e-13)


def test_stuck_frf_on_the_driven_mass_is_zero() -> None:
    assert np.all(stuck_frf(sdof(1, 1, 0.1, contact=0), [0.5, 1, 2]) == 0)


# ------------------------------------------------------------------------------ holding force

def test_holding_force_fig2_closed_form() -> None:
    """j = 1, d = 2: the spring and damper of element 2 act on m1: H = -(1 + 2 i xi rho) X2*."""
    rho = np.linspace(0, 4, 401)
    expected = -(1 + 2j * XI_FIG2 * rho) / (1 - rho**2 + 2j * XI_FIG2 * rho)
    assert_allclose(holding_force(fig2(), rho), expected, rtol=1e-12)


@pytest.mark.parametrize(("name", "condition"), [("connectivity-1", "damaged"),
                                                 ("connectivity-2", "damaged"),
                                                 ("damping-2", "safe"), ("damping-1", "damaged")])
def test_holding_force_from_the_frictionless_receptances(name: str, condition: str) -> None:
    """Second method: the frictionless chain forced by e_d and by the contact force H e_j has
    x_j = 0, so H = -G_jd / G_jj (G = D^-1), and then it moves as the stuck system."""
    chain = getattr(preset(name), condition)
    j = chain.contact
    rho = np.linspace(0.01, 5, 200)
    g_d = frf(chain, rho)
    g_j = frf(replace(chain, driven=j), rho)
    h = holding_force(chain, rho)
    assert_allclose(h, -g_d[:, j] / g_j[:, j], rtol=1e-9)
    assert_allclose(g_d + h[:, None] * g_j, stuck_frf(chain, rho), rtol=1e-8, atol=1e-10)


def test_holding_force_on_the_driven_mass_is_the_force() -> None:
    assert_allclose(holding_force(sdof(1, 1, 0.1, contact=0), [0, 1, 3]), [-1, -1, -1], atol=0)


# ------------------------------------------------------------------ breakaway and beta_lim

@pytest.mark.parametrize("beta", [0.1, 0.25, 0.5, 1, 1.5, 2, 4, 10, 50, 99, 100.006])
def test_breakaway_fig2_exact_closed_form(beta: float) -> None:
    assert_allclose(breakaway_frequencies(fig2(), beta), exact_fig2_breakaway(XI_FIG2, beta),
                    rtol=1e-10)


@pytest.mark.parametrize("beta", [0.25, 0.5, 1, 1.5, 2, 4, 10])
def test_paper_breakaway_agrees_with_the_exact_criterion_to_order_xi2(beta: float) -> None:
    """The paper drops the damper force (O(xi^2 / beta^2) in rho^2); the printed sign error of
    Eq. (15) would be off by O(1)."""
    rho_b1, rho_b2 = paper_breakaway(XI_FIG2, beta)
    exact = breakaway_frequencies(fig2(), beta)
    paper = np.array([rho_b2] if beta <= 1 else [rho_b1, rho_b2])
    assert rho_b1 == 0 or beta > 1
    assert_allclose(paper, exact, rtol=4 * XI_FIG2**2 * max(1, 1 / beta**2))


@pytest.mark.parametrize("xi", [0.0, 0.005, 0.05, 0.3])
def test_paper_breakaway_solves_eq13(xi: float) -> None:
    for beta in [0.3, 1, 1.7, 3]:
        if beta > paper_beta_lim(xi):
            continue
        for rho in paper_breakaway(xi, beta):
            if rho > 0:
                assert_allclose(1 / np.sqrt((1 - rho**2) ** 2 + 4 * xi**2 * rho**2), beta,
                                rtol=1e-12)


def test_paper_breakaway_special_values() -> None:
    xi = 0.05
    assert paper_breakaway(xi, 1.0) == (0.0, pytest.approx(np.sqrt(2 * (1 - 2 * xi**2)), 1e-14))
    b1, b2 = paper_breakaway(xi, paper_beta_lim(xi) * (1 - 1e-14))  # the interval closes
    assert b1 == pytest.approx(np.sqrt(1 - 2 * xi**2), rel=1e-6)
    assert b2 == pytest.approx(np.sqrt(1 - 2 * xi**2), rel=1e-6)
    assert all(np.isnan(paper_breakaway(xi, paper_beta_lim(xi) * 1.01)))


def test_paper_beta_lim_is_the_peak_of_eq13() -> None:
    for xi in [0.001, 0.005, 0.05, 0.3]:
        rho = np.sqrt(1 - 2 * xi**2)  # the peak of Eq. (13)
        assert_allclose(paper_beta_lim(xi), 1 / np.sqrt((1 - rho**2) ** 2 + 4 * xi**2 * rho**2),
                        rtol=1e-13)
    assert paper_beta_lim(0.0) == np.inf


@pytest.mark.parametrize("mu", [1.0, 1.3])
def test_beta_lim_fig2_exact_and_against_eq16(mu: float) -> None:
    got = beta_lim(fig2(mu))
    assert_allclose(got, exact_fig2_beta_lim(XI_FIG2) / mu, rtol=1e-11)
    # Eq. (16) misses the damper force and mu: 1 + O(xi^2) (here 2 xi^2 = 5e-5)
    assert_allclose(got * mu / paper_beta_lim(XI_FIG2), 1 + 2 * XI_FIG2**2, rtol=1e-7)


def test_mu_scales_the_level() -> None:
    """Sticking is decided by the static level mu * beta."""
    for beta in [0.3, 2, 20]:
        assert_allclose(breakaway_frequencies(fig2(mu=2), beta),
                        breakaway_frequencies(fig2(), 2 * beta), rtol=1e-13)


@pytest.mark.parametrize(("name", "condition"), [("connectivity-1", "damaged"),
                                                 ("connectivity-2", "damaged"),
                                                 ("damping-2", "damaged"), ("damping-1", "safe")])
def test_breakaway_against_brute_force(name: str, condition: str) -> None:
    """Every sign change of |H| - mu beta on a dense grid is found, each root is a crossing, and
    stuck_possible flips across each; beta_lim is the max."""
    chain = getattr(preset(name), condition)
    rho = np.linspace(1e-3, 12, 200_001)
    magnitude = np.abs(holding_force(chain, rho))
    assert magnitude.max() <= beta_lim(chain) * chain.mu * (1 + 1e-12)
    assert magnitude.max() >= beta_lim(chain) * chain.mu * (1 - 1e-3)  # grid step 6e-5
    for beta in [0.003, 0.01, 0.1, 0.25, 1, 5, 20]:
        level = chain.mu * beta
        brute = np.count_nonzero(np.diff(np.sign(magnitude - level)))
        roots = breakaway_frequencies(chain, beta)
        assert np.count_nonzero((roots > 1e-3) & (roots < 12)) == brute, beta
        if roots.size == 0:
            continue
        assert_allclose(np.abs(holding_force(chain, roots)), level, rtol=1e-10)
        sides = stuck_possible(chain, np.concatenate([roots * (1 - 1e-6), roots * (1 + 1e-6)]),
                               beta).reshape(2, -1)
        assert np.all(sides[0] != sides[1])


def test_narrow_stuck_window_at_the_damage_induced_antiresonance() -> None:
    """connectivity-1 damaged: the DIM makes |H| dip to ~0 near rho = 1.83, so for small beta a
    short interval is stuck between two close breakaway frequencies."""
    chain = preset("connectivity-1").damaged
    roots = breakaway_frequencies(chain, 0.01)
    assert 2 <= roots.size
    lo, hi = roots[0], roots[1]
    assert 0 < hi - lo < 0.02
    assert stuck_possible(chain, [(lo + hi) / 2], 0.01)[0]
    assert not stuck_possible(chain, [lo - 1e-3, hi + 1e-3], 0.01).any()


def test_contact_on_the_driven_mass_den_hartog() -> None:
    """j == d: |H| = 1, stuck at every rho iff mu beta >= 1, never otherwise; no breakaway."""
    chain = sdof(1, 1, 0.05, contact=0, mu=1.5)
    assert breakaway_frequencies(chain, 0.5).size == 0
    assert beta_lim(chain) == pytest.approx(1 / 1.5, rel=1e-15)
    rho = np.linspace(0, 3, 7)
    assert stuck_possible(chain, rho, 0.7).all()
    assert not stuck_possible(chain, rho, 0.6).any()


def test_undamped_stuck_system() -> None:
    """xi* = 0: |H| = 1 / |1 - rho^2| has an unbounded peak at rho = 1 (a grid point of the
    search); breakaway at rho^2 = 1 -/+ 1/beta; the FRF is NaN exactly on the resonance."""
    chain = Chain.from_structure(paper_structure(lam=4, gamma=5, alpha=0, c=0), driven=1,
                                 contact=0)
    assert_allclose(breakaway_frequencies(chain, 3.0), np.sqrt([1 - 1 / 3, 1 + 1 / 3]),
                    rtol=1e-12)
    assert beta_lim(chain) > 1e6
    assert np.isnan(stuck_frf(chain, [0.5, 1.0])[1, 1])
    assert_allclose(stuck_frf(chain, [0.5])[0], [0, 1 / 0.75], rtol=1e-14)


def test_beta_zero_never_sticks() -> None:
    assert breakaway_frequencies(fig2(), 0.0).size == 0
    assert not stuck_possible(fig2(), np.linspace(0.1, 3, 30), 0.0).any()


def test_regime_map_fig2b() -> None:
    chain = fig2()
    rho = np.linspace(0.01, 3, 300)
    beta = np.array([0.25, 0.5, 1, 2, 4, 150])
    got = regime_map(chain, rho, beta)
    assert got.stuck.shape == (6, 300)
    for b, row, breakaway in zip(beta, got.stuck, got.breakaway, strict=True):
        assert np.array_equal(row, stuck_possible(chain, rho, b))
        assert_allclose(breakaway, breakaway_frequencies(chain, b), rtol=1e-14)
    assert got.beta_lim == pytest.approx(beta_lim(chain), rel=1e-14)
    # beta = 0.25 (Fig. 2(c)-(e)): stick-slip below sqrt(5) = 2.236, stuck above (rho = 2.4)
    assert np.array_equal(got.stuck[0], rho > exact_fig2_breakaway(XI_FIG2, 0.25)[-1])
    assert got.stuck[-1].all()  # above beta_lim


# -------------------------------------------------------------------------------- bad input

BAD_INPUT = [
    (lambda: frf(fig2(), []), r"rho: expected a non-empty 1-D grid"),
    (lambda: frf(fig2(), [[0.1, 0.2]]), r"rho: expected a non-empty 1-D grid"),
    (lambda: frf(fig2(), [0.5, -1]), r"rho: expected finite values >= 0, got -1.0"),
    (lambda: holding_force(fig2(), [np.nan]), r"rho: expected finite values >= 0, got nan"),
    (lambda: stuck_frf(fig2().frictionless(), [1]), r"contact: expected a contact DOF"),
    (lambda: holding_force(fig2().frictionless(), [1]), r"contact: expected a contact DOF"),
    (lambda: beta_lim(fig2().frictionless()), r"contact: expected a contact DOF"),
    (lambda: breakaway_frequencies(fig2(), -0.1), r"beta: expected a finite friction ratio >= 0"),
    (lambda: stuck_possible(fig2(), [1], np.inf), r"beta: expected a finite friction ratio >= 0"),
    (lambda: regime_map(fig2(), [1], []), r"beta: expected a non-empty 1-D list"),
    (lambda: regime_map(fig2(), [1], [0.5, -2]), r"beta: expected a finite friction ratio"),
    (lambda: paper_breakaway(0.005, 0.0), r"beta: expected a finite friction ratio > 0"),
    (lambda: paper_breakaway(-0.1, 1.0), r"xi_star: expected a damping ratio in \[0, 1/sqrt"),
    (lambda: paper_beta_lim(0.8), r"xi_star: expected .* in \[0, 1/sqrt\(2\)\), got 0.8"),
]


@pytest.mark.parametrize(("call", "match"), BAD_INPUT)
def test_bad_input(call, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        call()
