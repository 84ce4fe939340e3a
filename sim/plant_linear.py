"""A plant's structure as the paper's model: its linear limits, and its one-joint `Chain`.

The linear limits are frictionless (every joint free) and fully stuck (every jointed mass held);
they bound the friction-dependent FRF the rig measures (the paper's Sec. 2.3 and 4.3, with several
joints): at low friction ratio beta = F / Q0 the response tends to the frictionless one, at high
beta to the fully-stuck one, and how damage changes each of the two predicts how the damage's
signature depends on the excitation level. The force acts on the driven mass directly (no exciter).

Both reuse `sim.linear` on a `Chain` in SI: reference mass 1 kg and stiffness 1 N/m, so that the
frequency ratio rho is the angular frequency (rad/s) and xbar = x k / Q0 is the displacement per
unit force (m/N).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim import linear
from sim.model import Chain
from sim.plant_config import PlantConfig

__all__ = ["LinearLimitError", "Modes", "joint_chain", "limit_chain", "modes", "receptance"]


class LinearLimitError(ValueError):
    """A limit or chain the structure does not have; the message names the parameter."""


def limit_chain(config: PlantConfig, scenario: str, *, stuck: bool = False) -> Chain:
    """The frictionless (`stuck=False`) or fully-stuck structure of `scenario` as an SI `Chain`
    without contact: every mass with a joint removed when stuck."""
    mass, stiffness, damping = config.structure_for(scenario).matrices()
    labels = config.structure_for(scenario).labels
    held = {j.mass for j in config.joints()} if stuck else set()
    if config.driven in held:
        raise LinearLimitError(f"structure.driven: expected a mass without joints for a "
                               f"fully-stuck limit, got mass {config.driven + 1}")
    keep = np.array([i for i in range(mass.shape[0]) if i not in held])
    sub = np.ix_(keep, keep)
    return Chain(mass[sub], stiffness[sub], damping[sub],
                 driven=int(np.flatnonzero(keep == config.driven)[0]),
                 labels=tuple(labels[i] for i in keep))


def receptance(config: PlantConfig, scenario: str, freq_hz: ArrayLike, *, stuck: bool = False
               ) -> NDArray[np.complex128]:
    """Driven-point displacement per unit driven-point force (m/N) at `freq_hz` (Hz) of the
    frictionless or fully-stuck structure."""
    chain = limit_chain(config, scenario, stuck=stuck)
    omega = 2.0 * np.pi * np.atleast_1d(np.asarray(freq_hz, dtype=float))
    return linear.frf(chain, omega)[:, chain.driven]


@dataclass(frozen=True)
class Modes:
    """Modes of a linear limit, ascending: undamped natural frequency (Hz), modal damping ratio
    (1), and the driven DOF's share phi_d^2 / sum phi^2 of each mass-normalized shape (1)."""

    freq_hz: NDArray[np.float64]
    damping_ratio: NDArray[np.float64]
    driven_share: NDArray[np.float64]


def modes(config: PlantConfig, scenario: str, *, stuck: bool = False) -> Modes:
    """The modes of the frictionless or fully-stuck structure in `scenario`."""
    chain = limit_chain(config, scenario, stuck=stuck)
    m = linear.modes(chain)
    share = m.shapes[chain.driven] ** 2 / np.sum(m.shapes**2, axis=0)
    return Modes(m.frequencies / (2 * np.pi), m.damping_ratios, share)


def joint_chain(config: PlantConfig, scenario: str, *, reference_mass_kg: float,
                reference_stiffness_n_per_m: float) -> tuple[Chain, float]:
    """A one-joint structure as the paper's `Chain` (contact on the jointed mass, mu = static /
    kinetic level) normalized by the reference m and k, and the joint's kinetic level F0 (N): the
    plant in direct mode under Q0 sin(omega t) then is Eq. (3) with beta = F0 / Q0 and
    rho = omega / sqrt(k / m), its displacement x = xbar Q0 / k."""
    joints = config.joints()
    if len(joints) != 1:
        raise LinearLimitError(f"structure.joints: expected exactly one joint for a Chain, "
                               f"got {len(joints)}")
    j = joints[0]
    if j.kinetic_n <= 0:
        raise LinearLimitError(f"structure.joints[1].kinetic_n: expected a value > 0 for a "
                               f"Chain, got {j.kinetic_n}")
    chain = Chain.from_structure(config.structure_for(scenario), driven=config.driven,
                                 contact=j.mass, mu=j.static_n / j.kinetic_n,
                                 reference_mass=reference_mass_kg,
                                 reference_stiffness=reference_stiffness_n_per_m)
    return chain, j.kinetic_n
