"""The channel table's warning and abort levels, checked by the loop every cycle (SI).

A channel's `warning` and `abort` are peak |value| levels in its unit (`sim.schema.channels`).
The loop compares each checked channel's value of the cycle with them (`checks`: column, warning,
abort, index, all in SI; a channel with an abort level only warns at it): past the warning it
counts the cycle and keeps the peak (`over`), and the run's stop record says which channels went
past it (`summary`); past the abort level it ramps the run down with `abort_reason`, which names
the channel. Made before the run, so the loop only compares floats and adds to a list.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from rig.loop.channels import COLUMN, extra_channels
from sim.schema.channels import Channel, column

__all__ = ["ChannelLevels"]


class ChannelLevels:
    """The levels of `table` on a run's row layout (`rig.loop.channels.run_columns`)."""

    def __init__(self, table: Sequence[Channel]) -> None:
        extras = extra_channels(table)
        self.extra = len(extras)
        self.extra_names = [c.name for c in extras]
        index = dict(COLUMN)
        index.update({column(c): len(COLUMN) + j for j, c in enumerate(extras)})
        self._checked = [c for c in table if c.warning is not None or c.abort is not None]
        self.checks = [
            (index[column(c)],
             (c.warning if c.warning is not None else c.abort) * c.scale,  # type: ignore[operator]
             c.abort * c.scale if c.abort is not None else math.inf, j)
            for j, c in enumerate(self._checked)]
        self.cycles_over = [0] * len(self._checked)
        self.peak = [0.0] * len(self._checked)

    def over(self, j: int, value: float) -> None:
        """Checked channel `j` is past its warning level with |value| (SI) this cycle."""
        self.cycles_over[j] += 1
        if value > self.peak[j]:
            self.peak[j] = value

    def abort_reason(self, j: int, value: float) -> str:
        """The run's reason when checked channel `j` passes its abort level with |value| (SI)."""
        c = self._checked[j]
        return (f"channel {c.name} abort level: |{c.name}| = {value / c.scale:.4g} {c.unit} > "
                f"abort = {c.abort:.4g} {c.unit}")

    def summary(self) -> str:
        """The channels that went past their warning level: cycles and peak, in their units
        ("" when none did)."""
        return "; ".join(
            f"{c.name}: {n} cycle(s) over the warning level "
            f"{c.warning if c.warning is not None else c.abort:.4g} {c.unit} "
            f"(peak {peak / c.scale:.4g} {c.unit})"
            for c, n, peak in zip(self._checked, self.cycles_over, self.peak, strict=True) if n)
