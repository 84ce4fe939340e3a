"""The response channels of a run's channel table, as the analysis uses them.

Every response channel (`sim.schema.channels.responses`: all but the reference force) is analysed
against the reference force `force_n`: its H1 (or H2) FRF is the column's SI quantity per newton,
a receptance (m/N) for displacement, a mobility ((m/s)/N) for velocity, an accelerance
((m/s^2)/N) for acceleration, V/N for a voltage. The *primary* response is the one the analysis
reported before there was a table: the encoder's displacement at the driven point (the column
`displacement_m`), else the table's first response; `rig analyze`'s single-channel keys (`frfs`,
`levels`) are its.
"""

from __future__ import annotations

from collections.abc import Sequence

from sim.schema.channels import Channel, column, per_newton, responses

__all__ = ["frf_unit", "primary", "select"]


def primary(channels: Sequence[Channel]) -> Channel | None:
    """The primary response of `channels` (a table or its responses), None without responses."""
    found = responses(channels)
    return next((c for c in found if column(c) == "displacement_m"), found[0] if found else None)


def frf_unit(channel: Channel) -> str:
    """The unit of the channel's FRF against the force: `m/N`, `(m/s)/N`, `(m/s^2)/N`, `V/N`."""
    return per_newton(channel.si_unit)


def select(channels: Sequence[Channel], names: Sequence[str] | None) -> list[Channel]:
    """The responses of `channels` named in `names` (None: all), in table order."""
    return [c for c in responses(channels) if names is None or c.name in names]
