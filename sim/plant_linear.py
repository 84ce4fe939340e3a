"""Linear limits of a plant's structure (SI): frictionless (every joint free) and fully stuck (every
jointed mass held), per scenario: driven-point receptance and modes.

These bound the friction-dependent FRF the rig measures (the paper's Sec. 2.3 and 4.3 with several
joints): at low friction ratio beta = F / Q0 the response tends to the frictionless one, at high
beta to the fully-stuck one, and how damage changes each of the two predicts how the damage's
signature depends on the excitation level. The force acts on the driven mass directly (no exciter).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from sim.plant_config import PlantConfig

__all__ = ["LinearLimitError", "Modes", "modes", "receptance"]


class LinearLimitError(ValueError):
    """The fully-stuck limit does not exist (the driven mass has a joint)."""


def _kept(config: PlantConfig, scenario: str, stuck: bool
          ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int]:
    """M, K, C of the moving DOFs and the driven DOF's index among them."""
    mass, stiffness, damping = config.structure_for(scenario).matrices()
    held = {j.mass for j in config.joints()} if stuck else set()
    if config.driven in held:
        raise LinearLimitError(f"structure.driven: expected a mass without joints for a "
                               f"fully-stuck limit, got mass {config.driven + 1}")
    keep = np.array([i for i in range(mass.shape[0]) if i not in held])
    sub = np.ix_(keep, keep)
    return mass[sub], stiffness[sub], damping[sub], int(np.flatnonzero(keep == config.driven)[0])


def receptance(config: PlantConfig, scenario: str, freq_hz: ArrayLike, *, stuck: bool = False
               ) -> NDArray[np.complex128]:
    """Driven-point displacement per unit driven-point force, m/N, at `freq_hz` (Hz); `stuck`:
    every mass with a joint held fixed, else every joint free."""
    m, k, c, d = _kept(config, scenario, stuck)
    f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
    out = np.empty(f.shape, dtype=complex)
    e = np.zeros(m.shape[0])
    e[d] = 1.0
    for i, fi in enumerate(f):
        w = 2.0 * np.pi * fi
        out[i] = np.linalg.solve(k - w * w * m + 1j * w * c, e)[d]
    return out


@dataclass(frozen=True)
class Modes:
    """Damped modes sorted by frequency: undamped-equivalent frequency |s| / 2 pi (Hz), damping
    ratio -Re(s) / |s|, and the driven DOF's share |psi_d|^2 / sum |psi|^2 of each mode."""

    freq_hz: NDArray[np.float64]
    damping_ratio: NDArray[np.float64]
    driven_share: NDArray[np.float64]


def modes(config: PlantConfig, scenario: str, *, stuck: bool = False) -> Modes:
    """The oscillatory modes of the frictionless or fully-stuck structure in `scenario`."""
    m, k, c, d = _kept(config, scenario, stuck)
    n = m.shape[0]
    a = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]])
    s, vec = scipy.linalg.eig(a)
    up = s.imag > 0
    s, vec = s[up], vec[:n, up]
    order = np.argsort(np.abs(s))
    s, vec = s[order], vec[:, order]
    share = np.abs(vec[d]) ** 2 / np.sum(np.abs(vec) ** 2, axis=0)
    return Modes(np.abs(s) / (2 * np.pi), -s.real / np.abs(s), share)
