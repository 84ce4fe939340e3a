"""Simulated response sensors: the channel table's channels read from the plant's state (SI).

Each reads the plant's true state at its node at the end of the cycle: displacement (m),
velocity (m/s) or acceleration (m/s^2, the change of velocity over the cycle divided by the
cycle: the mean acceleration over it, as a sensor sampled after a one-cycle boxcar), plus white
noise of the channel's `noise` (RMS) and quantized to its `resolution` (both given in the
channel's unit, used in SI). A node that is a member detached in another scenario (the bolted
bar's tip) moves with the mass it is bolted to where it is not detached. The noise comes from the
run's seed through its own stream, so the load cell's and the ambient force's sequences are those
of a run without response channels.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sim.plant import Plant
from sim.plant_config import PlantConfig
from sim.schema.channels import Channel

__all__ = ["ModelSensors"]

_NOISE_STREAM = 0x5E5
"""The noise's stream of the run's seed (`np.random.SeedSequence([seed, stream, channel])`)."""
_BLOCK = 4096
_KINDS = ("displacement", "velocity", "acceleration")


class ModelSensors:
    """The sensors of `channels` (each a displacement, velocity or acceleration at its node) on
    `plant` (the run's `config` and scenario); `values` in the order of `channels`: the simulated
    rig's `ch_<name>` columns in process, an emulated terminal's inputs over the bus."""

    def __init__(self, channels: Sequence[Channel], plant: Plant, config: PlantConfig,
                 seed: int) -> None:
        chosen = list(channels)
        self._plant = plant
        self._rate = 1.0 / plant.cycle_s
        dofs = [_dof_of(c.node, plant, config) for c in chosen]
        # per channel, made once: where its DOF's displacement and velocity sit in the state,
        # what it measures (0 displacement, 1 velocity, 2 acceleration), its noise RMS and step
        self._plan = [(*plant.state_index(d), _KINDS.index(c.quantity), c.resolution * c.scale, j)
                      for j, (d, c) in enumerate(zip(dofs, chosen, strict=True))]
        self._noise = [c.noise * c.scale for c in chosen]
        self._rng = [np.random.default_rng(np.random.SeedSequence([seed, _NOISE_STREAM, j]))
                     for j in range(len(chosen))]
        self._quiet = [0.0] * _BLOCK  # the draws of a channel without noise
        self._draws: list[list[float]] = [self._quiet for _ in chosen]
        self._next = _BLOCK
        self._velocity = [plant.state_of(d)[1] for d in dofs]
        self.values = [0.0] * len(chosen)

    def read(self) -> list[float]:
        """Each channel's reading of the cycle just stepped (SI), into `values` (reused). The hot
        path: Python floats and lists only (the noise drawn and scaled `_BLOCK` cycles at once)."""
        if self._next == _BLOCK:
            self._draws = [(noise * rng.standard_normal(_BLOCK)).tolist() if noise else self._quiet
                           for noise, rng in zip(self._noise, self._rng, strict=True)]
            self._next = 0
        i, values, item = self._next, self.values, self._plant.state.item
        velocity, draws, rate = self._velocity, self._draws, self._rate
        for at_x, at_v, kind, step, j in self._plan:
            v = item(at_v)
            if kind == 0:
                value = item(at_x) + draws[j][i]
            elif kind == 1:
                value = v + draws[j][i]
            else:
                value = (v - velocity[j]) * rate + draws[j][i]
            velocity[j] = v
            values[j] = round(value / step) * step if step else value
        self._next = i + 1
        return values


def _dof_of(node: str, plant: Plant, config: PlantConfig) -> int:
    """The plant's DOF at `node`: its own, or for a member not detached here its mass's."""
    labels = plant.labels
    if node in labels:
        return labels.index(node)
    for scenario in config.damage.values():
        for member in scenario.detach:
            if member.name == node:
                mass = config.structure.masses[config.structure.mass_index(member.mass, "mass")]
                return labels.index(mass.name)
    raise ValueError(f"node: expected a mass or a detachable member of the plant "
                     f"{config.name!r} ({', '.join(labels)}), got {node!r}")
