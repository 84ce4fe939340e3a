"""The linear limits of the paper's model: frictionless (beta = 0) and fully-stuck systems.

Everything is in the paper's non-dimensional groups (see `sim.model`): frequencies are relative to
sqrt(k/m) (rho for a forcing frequency, omega_r = rho * Omegabar_r for a natural one), displacements
are xbar = x k / Q0 and forces are relative to Q0. A harmonic force sin(tau) e_d has the complex
amplitude 1, and the steady response xbar(tau) = Im(X e^{i tau}) of Eq. (3) without friction solves

    D(rho) X = e_d,    D(rho) = K - rho^2 M + i rho C                                      (*)

so every phase here is relative to the force.

Sticking (Sec. 2.3, Eqs. 12-16). While m_j sticks at its rest position the rest moves as the
fully-stuck system (`Chain.stuck`) and the contact supplies the holding force H that keeps m_j at
rest. The exact criterion is |H(rho)| <= mu * beta: the static level mu*beta (not the kinetic beta
of Eq. 12), and H includes the dampers acting on m_j (not only the springs of Eq. 13). It assumes
that m_j sticks where the spring preload is zero (its rest position); a mass stuck elsewhere carries
a static preload, which this linear criterion does not see. The breakaway frequencies are where
|H| = mu * beta; see `breakaway_frequencies` and `paper_breakaway` for the paper's closed forms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from sim.breakaway import Magnitude, feature_grid, level_crossings, refine_extrema
from sim.model import Chain, ModelError

__all__ = [
    "Modes",
    "RegimeMap",
    "beta_lim",
    "breakaway_frequencies",
    "frf",
    "holding_force",
    "modes",
    "paper_beta_lim",
    "paper_breakaway",
    "regime_map",
    "rho_grid",
    "stuck_frf",
    "stuck_possible",
]


@dataclass(frozen=True)
class Modes:
    """Modal data of a linear chain (frequencies relative to sqrt(k/m), ascending).

    `frequencies`: undamped natural frequencies omega_r (Table B.1 lists them); `damping_ratios`:
    -Re(s)/|s| of the damped eigenvalue s matched to each mode (0 for a rigid-body mode, 1 for an
    overdamped mode, whose eigenvalues are real); `shapes`: (n, n_modes) undamped shapes with
    phi.T M phi = I, each signed so that its first non-negligible component is positive.

    For the paper's 2-DOF chain (delta = 0) omega_r = rho Omegabar_r of Eq. (9), and the shapes are
    Eq. (A.1) without its 1/rho: phi_r = [1, p_r] / sqrt(gamma + p_r^2), p_r = 1 / (1 - omega_r^2)
    (Eq. A.2). The paper's 1/rho is right for its M of Eq. (4), which carries rho^2; ours does not.
    """

    frequencies: NDArray[np.float64]
    damping_ratios: NDArray[np.float64]
    shapes: NDArray[np.float64]


def quadratic_eigenvalues(mass: NDArray[np.float64], damping: NDArray[np.float64],
                          stiffness: NDArray[np.float64]) -> NDArray[np.complex128]:
    """The finite roots s of det(s^2 M + s C + K) = 0 (any square, possibly singular M)."""
    n = mass.shape[0]
    if n == 0:
        return np.zeros(0, dtype=complex)
    eye, zero = np.eye(n), np.zeros((n, n))
    a = np.block([[zero, eye], [-stiffness, -damping]])
    b = np.block([[eye, zero], [zero, mass]])
    s = scipy.linalg.eig(a, b, right=False)
    return s[np.isfinite(s)]


def modes(chain: Chain) -> Modes:
    """Undamped frequencies and mass-normalized shapes, and the modal damping ratios of `chain`.

    Each mode r is matched to one damped eigenvalue s (Im s >= 0) by a minimum-cost assignment of
    |s - i omega_r|, which is exact for proportional damping and robust when modes are close.
    """
    eigenvalues, shapes = scipy.linalg.eigh(chain.stiffness, chain.mass)
    frequencies = np.sqrt(np.clip(eigenvalues, 0.0, None))
    lead = np.argmax(np.abs(shapes) > 1e-9 * np.abs(shapes).max(axis=0), axis=0)
    shapes = shapes * np.sign(shapes[lead, np.arange(chain.n)])
    s = quadratic_eigenvalues(chain.mass, chain.damping, chain.stiffness)
    s = s[s.imag >= 0]
    rows, cols = linear_sum_assignment(np.abs(s[None, :] - 1j * frequencies[:, None]))
    matched = s[cols[np.argsort(rows)]]
    size = np.abs(matched)
    damping_ratios = np.divide(-matched.real, size, out=np.zeros(chain.n), where=size > 0)
    return Modes(frequencies, damping_ratios, shapes)


def checked_grid(values: ArrayLike, name: str, lowest: float = 0.0, *,
                 strict: bool = False) -> NDArray[np.float64]:
    """`values` as a non-empty 1-D array of finite values >= `lowest` (> if `strict`);
    `ModelError` names `name` otherwise. The one grid check of `sim` and the studies."""
    grid = np.atleast_1d(np.asarray(values, dtype=float))
    if grid.ndim != 1 or grid.size == 0:
        raise ModelError(f"{name}: expected a non-empty 1-D grid, got shape {grid.shape}")
    bad = ~np.isfinite(grid) | ((grid <= lowest) if strict else (grid < lowest))
    if bad.any():
        relation = ">" if strict else ">="
        raise ModelError(f"{name}: expected finite values {relation} {lowest:g}, "
                         f"got {float(grid[bad][0])!r}")
    return grid


def rho_grid(rho: ArrayLike) -> NDArray[np.float64]:
    """`rho` as a 1-D array of finite values >= 0; `ModelError` names `rho` otherwise."""
    return checked_grid(rho, "rho")


def _dynamic_stiffness(chain: Chain, rho: NDArray[np.float64]) -> NDArray[np.complex128]:
    """D(rho) of Eq. (*), shape (len(rho), n, n)."""
    r = rho[:, None, None]
    return chain.stiffness - r**2 * chain.mass + 1j * r * chain.damping


def frf(chain: Chain, rho: ArrayLike) -> NDArray[np.complex128]:
    """Frictionless complex transmissibility X(rho) = D(rho)^-1 e_d, shape (len(rho), n).

    The contact is ignored (beta = 0). Units: xbar = x k / Q0 per unit force on the driven DOF.
    NaN where D(rho) is singular (exactly at a resonance of an undamped mode).
    """
    grid = rho_grid(rho)
    force = np.zeros((chain.n, 1), dtype=complex)
    force[chain.driven] = 1.0
    dynamic = _dynamic_stiffness(chain, grid)
    try:
        return np.linalg.solve(dynamic, np.broadcast_to(force, (grid.size, chain.n, 1)))[..., 0]
    except np.linalg.LinAlgError:
        out = np.full((grid.size, chain.n), np.nan, dtype=complex)
        for i, d in enumerate(dynamic):
            try:
                out[i] = np.linalg.solve(d, force)[:, 0]
            except np.linalg.LinAlgError:
                pass  # singular: stays NaN
        return out


def _stuck_chain(chain: Chain) -> Chain | None:
    """`chain.stuck()`, or None when the contact is on the driven mass (then nothing moves)."""
    if chain.contact is None:
        raise ModelError("contact: expected a contact DOF for a fully-stuck system, got None")
    return None if chain.contact == chain.driven else chain.stuck()


def _stuck_response(chain: Chain, stuck: Chain | None,
                    grid: NDArray[np.float64]) -> NDArray[np.complex128]:
    out = np.zeros((grid.size, chain.n), dtype=complex)
    if stuck is not None:
        out[:, chain.free_dofs_when_stuck()] = frf(stuck, grid)
    return out


def _holding(chain: Chain, stuck: Chain | None,
             grid: NDArray[np.float64]) -> NDArray[np.complex128]:
    j = chain.contact
    row = _dynamic_stiffness(chain, grid)[:, j, :]
    x_stuck = _stuck_response(chain, stuck, grid)
    return np.einsum("rk,rk->r", row, x_stuck) - (1.0 if stuck is None else 0.0)


def stuck_frf(chain: Chain, rho: ArrayLike) -> NDArray[np.complex128]:
    """FRF of the fully-stuck system (`chain.stuck()`) on all n DOFs, the contact DOF = 0.

    When the contact is on the driven mass (j == d) nothing else is forced: all zeros.
    """
    grid = rho_grid(rho)
    return _stuck_response(chain, _stuck_chain(chain), grid)


def holding_force(chain: Chain, rho: ArrayLike) -> NDArray[np.complex128]:
    """Complex amplitude (per unit Q0) of the force the contact exerts on m_j to hold it at rest.

    H = (D(rho) X*)_j - delta_jd, with X* = `stuck_frf`: it balances the springs and dampers acting
    on m_j and, when j == d, the external force (then H = -1). In Eq. (3) beta f = -H while m_j
    sticks, so the contact can stick iff |H| <= mu * beta. For configuration 1 of the paper
    (j = 1, d = 2): H = -(1 + 2 i xi* rho) X2*, of which Eq. (13) keeps only the spring part.
    """
    grid = rho_grid(rho)
    return _holding(chain, _stuck_chain(chain), grid)


def _check_beta(beta: float) -> float:
    if not (np.isfinite(beta) and beta >= 0):
        raise ModelError(f"beta: expected a finite friction ratio >= 0, got {beta!r}")
    return float(beta)


def _holding_profile(chain: Chain) -> tuple[Magnitude, NDArray[np.float64], NDArray[np.float64]]:
    """|H| as a function of rho, a grid of rho > 0 resolving all its peaks and dips, |H| on it.

    The peaks of |H| are at the damped eigenvalues of the stuck system (the grid is dense there);
    near a zero of H, |H| is V-shaped over a wide range, so the dip shows on the grid as a local
    minimum and `refine_extrema` locates it like every peak.
    """
    stuck = _stuck_chain(chain)
    poles = (np.zeros(0, dtype=complex) if stuck is None
             else quadratic_eigenvalues(stuck.mass, stuck.damping, stuck.stiffness))
    scale = max(1.0, float(np.abs(poles).max(initial=0.0)))

    def magnitude(r: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.abs(_holding(chain, stuck, r))

    grid = feature_grid(poles, scale)
    values = magnitude(grid)
    finite = np.isfinite(values)  # a grid point exactly on an undamped pole
    return magnitude, *refine_extrema(magnitude, grid[finite], values[finite])


def breakaway_frequencies(chain: Chain, beta: float) -> NDArray[np.float64]:
    """All rho > 0 with |H(rho)| = mu * beta, ascending (brentq on a grid refined at resonances).

    Between two consecutive breakaway frequencies (and below the first, above the last) the fully
    stuck state is either possible throughout or nowhere: `stuck_possible` at any rho inside
    tells which. With |H(0)| > mu * beta (the paper's beta <= 1 for configuration 1) the range
    below the first one is not stuck. A contact on the driven mass has |H| = 1: no breakaway.
    """
    level = chain.mu * _check_beta(beta)
    if level == 0.0:
        return np.zeros(0)
    return level_crossings(*_holding_profile(chain), level)


def stuck_possible(chain: Chain, rho: ArrayLike, beta: float) -> NDArray[np.bool_]:
    """Whether the fully-stuck steady state exists at each rho: |H(rho)| <= mu * beta.

    With mu > 1 it can coexist with a stick-slip solution; which one a test shows depends on the
    history (`sim.steady` documents its choice).
    """
    level = chain.mu * _check_beta(beta)
    return np.abs(holding_force(chain, rho)) <= level


def beta_lim(chain: Chain) -> float:
    """max over rho of |H(rho)| / mu: for beta above it the contact sticks at every frequency.

    When the stuck system has an undamped mode the peak is unbounded; the value is then only the
    largest |H| / mu met on the search grid near that pole (a large lower bound).
    """
    _, _, values = _holding_profile(chain)
    return float(values.max()) / chain.mu


def _check_xi(xi_star: float) -> float:
    if not (np.isfinite(xi_star) and 0 <= xi_star < np.sqrt(0.5)):
        raise ModelError(f"xi_star: expected a damping ratio in [0, 1/sqrt(2)), got {xi_star!r}")
    return float(xi_star)


def paper_breakaway(xi_star: float, beta: float) -> tuple[float, float]:
    """The paper's breakaway frequencies (rho_B1, rho_B2), Eqs. (14)-(15) corrected.

    Eq. (13), |X2*| = 1 / sqrt((1 - rho^2)^2 + 4 xi*^2 rho^2) = beta, is a quadratic in rho^2:

        rho_B1,2^2 = (1 - 2 xi*^2) -/+ sqrt((1 - 2 xi*^2)^2 - (1 - 1/beta^2)).

    Eq. (14) is rho_B1 (0 when beta <= 1); the printed Eq. (15) has both signs of rho_B2 wrong
    (it prints "- sqrt(... + (1 - 1/beta^2))"); the form above gives sqrt(2 (1 - 2 xi*^2)) at
    beta = 1, as the text says. Stick-slip for rho_B1 < rho < rho_B2, fully stuck outside; for
    beta > `paper_beta_lim` there is no such interval and both are NaN.

    This is configuration 1 only (j = 1, d = 2, delta = 0), spring force only and the kinetic level
    beta. The exact criterion (`breakaway_frequencies`) uses |H| = sqrt(1 + 4 xi*^2 rho^2) |X2*|
    and mu * beta = L: rho^2 = a -/+ sqrt(a^2 - (1 - 1/L^2)) with a = 1 - 2 xi*^2 (1 - 1/L^2);
    with mu = 1 the two differ by O(xi*^2 / beta^2) in rho^2.
    """
    xi = _check_xi(xi_star)
    if not (np.isfinite(beta) and beta > 0):
        raise ModelError(f"beta: expected a finite friction ratio > 0, got {beta!r}")
    a = 1.0 - 2.0 * xi**2
    discriminant = a**2 - (1.0 - 1.0 / beta**2)
    if discriminant < 0:
        return float("nan"), float("nan")
    root = np.sqrt(discriminant)
    rho_b1 = 0.0 if beta <= 1 else float(np.sqrt(a - root))
    return rho_b1, float(np.sqrt(a + root))


def paper_beta_lim(xi_star: float) -> float:
    """Eq. (16): beta_lim = 1 / (2 xi* sqrt(1 - xi*^2)), the peak of Eq. (13) over rho.

    The exact peak of |H| (damper term included) is larger by a factor 1 + O(xi*^2).
    """
    xi = _check_xi(xi_star)
    return float("inf") if xi == 0 else 1.0 / (2.0 * xi * np.sqrt(1.0 - xi**2))


@dataclass(frozen=True)
class RegimeMap:
    """Fig. 2(b) from the linear criteria: where the fully-stuck state is possible.

    `stuck[b, r]` is `stuck_possible` at (beta[b], rho[r]); `breakaway[b]` the breakaway
    frequencies of beta[b]; `beta_lim` as in `beta_lim`.
    """

    rho: NDArray[np.float64]
    beta: NDArray[np.float64]
    stuck: NDArray[np.bool_]
    breakaway: list[NDArray[np.float64]]
    beta_lim: float


def regime_map(chain: Chain, rho: ArrayLike, beta: ArrayLike) -> RegimeMap:
    """The regime map on the grid rho x beta (friction ratios beta >= 0)."""
    rhos = rho_grid(rho)
    betas = np.atleast_1d(np.asarray(beta, dtype=float))
    if betas.ndim != 1 or betas.size == 0:
        raise ModelError(f"beta: expected a non-empty 1-D list of friction ratios, "
                         f"got shape {betas.shape}")
    for b in betas:
        _check_beta(b)
    magnitude, grid, values = _holding_profile(chain)
    levels = chain.mu * betas
    stuck = magnitude(rhos)[None, :] <= levels[:, None]
    breakaway = [level_crossings(magnitude, grid, values, level) if level > 0 else np.zeros(0)
                 for level in levels]
    return RegimeMap(rhos, betas, stuck, breakaway, float(values.max()) / chain.mu)
