"""The channel table's warning and abort levels, checked by the loop every cycle (SI).

A channel's `warning` and `abort` are peak |value| levels in its unit (`sim.schema.channels`),
each a number or a curve over the chirp's instantaneous frequency. The loop compares each checked
channel's value of the cycle with the lowest warning level it has at any frequency (`checks`:
column, that level, index, in SI; a channel with an abort level only warns at it), a float
comparison; only past it does `over` look up the levels at the cycle's chirp frequency: past the
warning it counts the cycle and keeps the peak, and the run's stop record says which channels
went past it (`summary`); past the abort level `over` says so and the loop ramps the run down with
`abort_reason`, which names the channel (and the frequency, for a curve). Made before the run.
"""

from __future__ import annotations

from collections.abc import Sequence

from rig.loop.channels import COLUMN, extra_channels
from sim.schema.channels import Channel, LevelCurve, column, level_at, lowest_level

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
        self._warning = [c.warning if c.warning is not None else c.abort for c in self._checked]
        self.checks = [(index[column(c)], lowest_level(w) * c.scale, j)  # type: ignore[arg-type]
                       for j, (c, w) in enumerate(zip(self._checked, self._warning, strict=True))]
        self.cycles_over = [0] * len(self._checked)
        self.peak = [0.0] * len(self._checked)

    def over(self, j: int, value: float, f_hz: float) -> bool:
        """Checked channel `j` has |value| (SI) past its lowest warning level this cycle, at the
        chirp frequency `f_hz` (Hz): counted if past the warning level there; True if past the
        abort level there."""
        c = self._checked[j]
        if value <= level_at(self._warning[j], f_hz) * c.scale:  # type: ignore[arg-type]
            return False
        self.cycles_over[j] += 1
        if value > self.peak[j]:
            self.peak[j] = value
        return c.abort is not None and value > level_at(c.abort, f_hz) * c.scale

    def abort_reason(self, j: int, value: float, f_hz: float) -> str:
        """The run's reason when checked channel `j` passes its abort level with |value| (SI)
        at the chirp frequency `f_hz` (Hz)."""
        c = self._checked[j]
        assert c.abort is not None
        at = f" at {f_hz:.3g} Hz" if isinstance(c.abort, LevelCurve) else ""
        return (f"channel {c.name} abort level: |{c.name}| = {value / c.scale:.4g} {c.unit} > "
                f"abort = {level_at(c.abort, f_hz):.4g} {c.unit}{at}")

    def summary(self) -> str:
        """The channels that went past their warning level: cycles and peak, in their units
        ("" when none did)."""
        return "; ".join(
            f"{c.name}: {n} cycle(s) over the warning "
            + ("curve" if isinstance(w, LevelCurve) else f"level {w:.4g} {c.unit}")
            + f" (peak {peak / c.scale:.4g} {c.unit})"
            for c, w, n, peak in zip(self._checked, self._warning, self.cycles_over, self.peak,
                                     strict=True) if n)
