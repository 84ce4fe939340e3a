"""The in-process simulated rig: `sim.plant` behind the backend protocol of `rig.backends.base`.

`open` builds the plant (at rest, its seed's sequences from the start); `exchange` steps it one
cycle with the drive held and returns the load cell's and the encoder's readings, and those of
the channel table's simulated response sensors (`sim.channel_sensors`), in one reused
`Sample`; `close` leaves it. Every cycle is fresh (`ok` is always True). The loop may run it in
virtual time (as fast as it goes) or paced.
"""

from __future__ import annotations

from collections.abc import Sequence

from rig.backends.base import BackendError, BackendInfo, Sample
from rig.loop.channels import extra_channels
from sim.channel_sensors import ModelSensors
from sim.plant import Plant, PlantConfig
from sim.schema.channels import DEFAULT_TABLE, Channel

__all__ = ["SimBackend"]


class SimBackend:
    """The simulated plant `plant_config` in `scenario`, its noise and friction scatter from
    `seed`, measured as the channel table `channels` says."""

    def __init__(self, plant_config: PlantConfig, scenario: str = "safe", seed: int = 0,
                 channels: Sequence[Channel] = DEFAULT_TABLE) -> None:
        self.plant_config = plant_config
        self.scenario = scenario
        self.seed = int(seed)
        self.channels = tuple(channels)
        self._plant: Plant | None = None
        self._sensors: ModelSensors | None = None
        self._sample = Sample()

    def open(self) -> BackendInfo:
        """Build the plant at rest; the drive starts at 0 V."""
        c = self.plant_config
        self._plant = Plant(c, self.scenario, self.seed)
        self._sensors = ModelSensors(extra_channels(self.channels), self._plant, c, self.seed)
        self._sample = Sample(responses=self._sensors.values)
        levels = ", ".join(
            f"{'+'.join(names)} {static:.4g}/{kinetic:.4g} N" for names, (static, kinetic)
            in zip(self._plant.contacts, self._plant.friction_levels_n, strict=True))
        return BackendInfo(
            kind="sim", cycle_s=self._plant.cycle_s,
            description=f"simulated plant {c.name!r}, scenario {self.scenario!r}, "
                        f"seed {self.seed}",
            details={"plant": c.name, "scenario": self.scenario, "seed": str(self.seed),
                     "exciter": c.exciter.mode, "friction_static_kinetic": levels},
            drive_limit_v=c.sensors.dac.range_v)

    def exchange(self, drive_v: float) -> Sample:
        """Step the plant one cycle with `drive_v` (V) held; the same `Sample`, refilled."""
        plant = self._plant
        if plant is None:
            raise BackendError("exchange: expected an open backend (call open() first), got a "
                               "closed one")
        sample = self._sample
        sample.force_n, sample.displacement_m = plant.step(drive_v)
        if sample.responses:
            self._sensors.read()  # type: ignore[union-attr]  # refills sample.responses
        return sample

    def close(self) -> None:
        """Leave the plant; safe to call twice."""
        self._plant = None

    @property
    def plant(self) -> Plant | None:
        """The plant while open (its true state, for tests and studies)."""
        return self._plant
