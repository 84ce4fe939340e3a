"""Appendix A: the boundary of continuous motion (two stops per cycle, never sticking).

Den Hartog's construction for an undamped chain with one Coulomb contact on m_j, as in [31] and
Eqs. (A.3)-(A.6) of the paper, in the groups of `sim.model` (omega_r, phi_r from `sim.linear.modes`;
the paper's psi_r = phi_r / rho and Omegabar_r = omega_r / rho, since its M of Eq. 4 carries rho^2).

With theta = tau - tau0 measured from a stop of m_j, the friction force is the square wave
beta sgn(sin theta) and the periodic response is the harmonic one plus the modal response to it:

    x(theta) = X sin(theta + tau0)
               - beta sum_r phi_r phi_jr / omega_r^2 [1 - cos(W_r theta) - T_r sin(W_r theta)]

for 0 <= theta <= pi, antiperiodic over pi, with W_r = Omegabar_r, T_r = tan(pi W_r / 2)
= sin(pi W_r) / (1 + cos(pi W_r)) and X = (K - rho^2 M)^-1 e_d. With V = X_j (Eq. A.4) and
U = sum psi_jr^2 T_r / W_r (Eq. A.5):

- the stop at theta = 0 (x_j' = 0) needs cos(tau0) = -beta U / V, so P = sqrt(V^2 - beta^2 U^2);
- no stop inside (0, pi): x_j'(theta) = P sin(theta) - beta sum_r psi_jr^2 g_r(theta) > 0, with
  g_r(theta) = [sin(W_r theta) + T_r (cos(theta) - cos(W_r theta))] / W_r, i.e. P > beta S with
  S = sup over theta of sum_r psi_jr^2 g_r(theta) / sin(theta);
- no sticking at the stop: the force on m_j other than friction exceeds mu beta there, i.e.
  rho^2 m_j x_j''(0+) + beta > mu beta, i.e. P > beta mu / (m_j rho^2).

Together: beta < |V| / sqrt(U^2 + max(S, mu / (m_j rho^2))^2), which is Eq. (A.3) with the square
on the max term that the paper misses (m_j = gamma for configuration 1). Eq. (A.6) takes the max
of each modal term |g_r / sin| separately, which bounds our S from above: its boundary is lower
(sufficient, not exact). S >= 1 / (m_j rho^2) (its limit at theta -> 0), so with mu = 1 the
sticking condition is implied by the no-stop one.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from sim.linear import frf, modes, rho_grid
from sim.model import Chain, ModelError

__all__ = ["continuous_boundary"]

_THETA_SAMPLES = 2000


def _inner_sum(theta: NDArray[np.float64], weights: NDArray[np.float64],
               w: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """sum_r weights_r g_r(theta) / sin(theta) for theta in (0, pi)."""
    th = theta[:, None]
    g = (np.sin(w * th) + t * (np.cos(th) - np.cos(w * th))) / w
    return (g @ weights) / np.sin(theta)


def _u_and_s(rho: float, frequencies: NDArray[np.float64],
             shape_j: NDArray[np.float64]) -> tuple[float, float]:
    """U (Eq. A.5) and the exact S (the sup of the no-stop condition) at one rho."""
    w = frequencies / rho
    t = np.tan(np.pi * w / 2)
    weights = shape_j**2 / rho**2
    theta = np.pi * (np.arange(_THETA_SAMPLES) + 0.5) / _THETA_SAMPLES
    values = _inner_sum(theta, weights, w, t)
    i = int(np.argmax(values))
    lo, hi = theta[max(i - 1, 0)], theta[min(i + 1, theta.size - 1)]
    best = minimize_scalar(lambda th: -_inner_sum(np.array([th]), weights, w, t)[0],
                           bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
    return float(weights @ (t / w)), max(float(values[i]), -float(best.fun))


def continuous_boundary(chain: Chain, rho: ArrayLike) -> NDArray[np.float64]:
    """The largest friction ratio beta with continuous motion of m_j, at each rho > 0.

    The viscous damping of `chain` is ignored (the construction is for the undamped chain); for a
    lightly damped chain it approximates the boundary of Fig. 2(b). 0 where a super-harmonic of
    the friction wave is resonant (W_r an odd integer) or at an antiresonance of X_j; the
    contact mass must have a diagonal mass entry m_j.
    """
    grid = rho_grid(rho)
    if np.any(grid == 0):
        raise ModelError("rho: expected values > 0 for the continuous-motion boundary, got 0.0")
    if chain.contact is None:
        raise ModelError("contact: expected a contact DOF for the continuous boundary, got None")
    j = chain.contact
    m_j = chain.mass[j, j]
    if np.count_nonzero(chain.mass[j]) != 1:
        raise ModelError(f"mass: expected no mass coupling of the contact DOF {j + 1}, "
                         f"got row {chain.mass[j].tolist()}")
    undamped = Chain(chain.mass, chain.stiffness, np.zeros_like(chain.damping), chain.driven, j,
                     chain.mu)
    m = modes(undamped)
    v = frf(undamped, grid)[:, j].real
    out = np.empty(grid.size)
    for k, r in enumerate(grid):
        u, s = _u_and_s(float(r), m.frequencies, m.shapes[j])
        out[k] = abs(v[k]) / np.hypot(u, max(s, chain.mu / (m_j * r**2)))
    return out
