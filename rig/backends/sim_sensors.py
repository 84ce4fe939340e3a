"""The simulated rig's response sensors: the channel table's `input: model` channels (SI).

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

__all__ = ["ModelSensors", "model_channels"]

_NOISE_STREAM = 0x5E5
"""The noise's stream of the run's seed (`np.random.SeedSequence([seed, stream, channel])`)."""
_BLOCK = 4096


def model_channels(channels: Sequence[Channel]) -> list[Channel]:
    """The channels this module simulates (`input: model`), in table order: the run file's
    `ch_<name>` columns and `Sample.responses`, in that order."""
    return [c for c in channels if c.input == "model"]


class ModelSensors:
    """The `model` channels of `channels` on `plant` (the run's `config` and `scenario`)."""

    def __init__(self, channels: Sequence[Channel], plant: Plant, config: PlantConfig,
                 seed: int) -> None:
        chosen = model_channels(channels)
        self._plant = plant
        self._dt = plant.cycle_s
        dofs = [_dof_of(c.node, plant, config) for c in chosen]
        self._index = [plant.state_index(d) for d in dofs]
        self._kind = [c.quantity for c in chosen]
        self._step = [c.resolution * c.scale for c in chosen]
        self._noise = [c.noise * c.scale for c in chosen]
        self._rng = [np.random.default_rng(np.random.SeedSequence([seed, _NOISE_STREAM, j]))
                     for j in range(len(chosen))]
        self._draws = [np.zeros(_BLOCK) for _ in chosen]
        self._next = _BLOCK
        self._velocity = [plant.state_of(d)[1] for d in dofs]
        self.values = [0.0] * len(chosen)

    def read(self) -> list[float]:
        """Each channel's reading of the cycle just stepped (SI), into `values` (reused)."""
        if self._next == _BLOCK:
            for rng, draws in zip(self._rng, self._draws, strict=True):
                draws[:] = rng.standard_normal(_BLOCK)
            self._next = 0
        i, values, z = self._next, self.values, self._plant.state
        for j, (at_x, at_v) in enumerate(self._index):
            x, v = float(z[at_x]), float(z[at_v])
            kind = self._kind[j]
            if kind == "displacement":
                value = x
            elif kind == "velocity":
                value = v
            else:
                value = (v - self._velocity[j]) / self._dt
            self._velocity[j] = v
            value += self._noise[j] * self._draws[j][i]
            step = self._step[j]
            values[j] = round(value / step) * step if step > 0 else value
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
