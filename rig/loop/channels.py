"""The channels of a run: one row per cycle in the ring buffer and in the HDF5 file.

The column order is fixed here and only here; the recorder writes these descriptions (name, unit,
dtype, meaning) into every run file, and readers look columns up by name.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from sim.schema.channels import Channel as TableChannel
from sim.schema.channels import column

__all__ = ["CHANNELS", "COLUMN", "Channel", "extra_channels", "run_columns"]


@dataclass(frozen=True)
class Channel:
    """One recorded column: `name` (snake_case, unit suffix), `unit` (SI or dB), meaning."""

    name: str
    unit: str
    description: str


CHANNELS: tuple[Channel, ...] = (
    Channel("time_s", "s", "time since the start of the run (cycle index x period)"),
    Channel("drive_v", "V", "drive command sent to the exciter's amplifier in this cycle"),
    Channel("force_n", "N", "measured force at the driven point (load cell in the stinger)"),
    Channel("displacement_m", "m", "measured displacement of the driven point (encoder)"),
    Channel("chirp_freq_hz", "Hz", "instantaneous frequency of the chirp"),
    Channel("chirp_phase_rad", "rad", "chirp phase, integrated from the instantaneous frequency"),
    Channel("target_force_n", "N", "force amplitude the controller holds (level Q0 x fade)"),
    Channel("force_amplitude_n", "N", "force amplitude at the chirp frequency (tracking filter)"),
    Channel("drive_amplitude_v", "V", "drive amplitude set by the controller"),
    Channel("lateness_s", "s", "how late this cycle started after its deadline"),
    Channel("ok", "1", "1 if the cycle's inputs were fresh, 0 for a lost frame or WKC error"),
)

COLUMN: dict[str, int] = {c.name: i for i, c in enumerate(CHANNELS)}


def extra_channels(table: Sequence[TableChannel]) -> list[TableChannel]:
    """The table's channels with a column of their own (`ch_<name>`), in order: the backend's
    `Sample.responses`."""
    return [c for c in table if column(c) not in COLUMN]


def run_columns(table: Sequence[TableChannel]) -> tuple[Channel, ...]:
    """A run's columns: `CHANNELS`, then one per `extra_channels` (SI)."""
    return CHANNELS + tuple(
        Channel(column(c), c.si_unit, f"{c.quantity} at {c.node} {c.direction} ({c.input}), "
                                      f"channel {c.name!r}") for c in extra_channels(table))
