"""X-y plots of FRFs drawn in a rerun 2-D view: curves, axes and legend as line strips and labelled
points in plot coordinates (docs/live-view.md, "Why line strips in a 2-D view").

rerun 0.41 has no x-y plot: a TimeSeriesView plots against the viewer's one active timeline (the
run's `time`, which the signal panels need), a BarChartView draws bars from 0. A Spatial2DView draws
`LineStrips2D` at any coordinates but has no axes, so they are drawn here too: a frame with grid
lines and tick labels (`Points2D` labels), and a legend right of the plot.

Plot coordinates: x = `PLOT_W` (f - f_start) / (f_stop - f_start) over the chirp's band, y = -v x
`Quantity.per_unit` (a 2-D view's y points down; its scale is the same on both axes, so the
per-unit scales set the aspect: about 2.5 : 1). The y ranges are fixed (magnitude -160 to -40 dB re
1 m/N: 10 nm/N to 10 mm/N), so every run of a campaign maps the same way and their curves, grids
and legends overlay exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr
from numpy.typing import NDArray

__all__ = ["MAGNITUDE_OF", "PLOT_W", "QUANTITIES", "Frame", "Quantity", "axes", "bounds", "legend",
           "strips"]

PLOT_W = 1000.0  # width of the plot area, plot units
_GRID = (70, 70, 70)
_TICK = (190, 190, 190)
_LEGEND_ROW = 55.0  # plot units between legend rows
_LEGEND_X = 110.0   # the legend's middle right of the plot, plot units


@dataclass(frozen=True)
class Quantity:
    """A y quantity: plot units per unit, the plot's range (values beyond it are drawn at its
    edge), the grid step, and its tick format."""

    per_unit: float
    span: tuple[float, float]
    step: float
    fmt: str


QUANTITIES: dict[str, Quantity] = {
    "magnitude_db": Quantity(3.0, (-160.0, -40.0), 20.0, "{:.0f}"),  # dB re 1 m/N
    "phase_deg": Quantity(1.0, (-180.0, 180.0), 90.0, "{:.0f}"),     # deg
    "coherence": Quantity(360.0, (0.0, 1.0), 0.25, "{:.2f}"),        # 1
    # a response channel's FRF against the force, by the channel's quantity: 120 dB spans about
    # the 35 kg driven point's (|H| ~ 1/(m w^2) x w^n) and a light part's resonance
    "velocity_db": Quantity(3.0, (-130.0, -10.0), 20.0, "{:.0f}"),      # dB re 1 (m/s)/N
    "acceleration_db": Quantity(3.0, (-100.0, 20.0), 20.0, "{:.0f}"),   # dB re 1 (m/s^2)/N
    "voltage_db": Quantity(3.0, (-100.0, 20.0), 20.0, "{:.0f}"),        # dB re 1 V/N
    "force_db": Quantity(3.0, (-60.0, 60.0), 20.0, "{:.0f}"),           # dB re 1 N/N
}

MAGNITUDE_OF: dict[str, str] = {"displacement": "magnitude_db", "velocity": "velocity_db",
                                "acceleration": "acceleration_db", "voltage": "voltage_db",
                                "force": "force_db"}
"""The y quantity of the FRF magnitude of a response channel of each quantity (`sim.schema`)."""


@dataclass(frozen=True)
class Frame:
    """The frequency axis of the plots: the chirp's band (Hz)."""

    f_start_hz: float
    f_stop_hz: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.f_start_hz) and math.isfinite(self.f_stop_hz)
                and self.f_stop_hz > self.f_start_hz):
            raise ValueError(f"band_hz: expected f_start < f_stop, finite, got "
                             f"({self.f_start_hz!r}, {self.f_stop_hz!r})")

    def x(self, f_hz: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Plot x of frequencies (Hz)."""
        return PLOT_W * (np.asarray(f_hz, dtype=float) - self.f_start_hz) / (
            self.f_stop_hz - self.f_start_hz)

    def ticks_hz(self) -> NDArray[np.float64]:
        """Frequency ticks: a step of 1, 2 or 5 x 10^k, 5 to 10 ticks over the band."""
        span = self.f_stop_hz - self.f_start_hz
        base = 10.0 ** math.floor(math.log10(span / 5))
        step = next(m * base for m in (1, 2, 5, 10) if span / (m * base) <= 10)
        return np.arange(math.ceil(self.f_start_hz / step - 1e-9),
                         math.floor(self.f_stop_hz / step + 1e-9) + 1) * step


def y_of(quantity: str, values: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """Plot y of values of `quantity`."""
    return -QUANTITIES[quantity].per_unit * np.asarray(values, dtype=float)


def strips(frame: Frame, quantity: str, f_hz: NDArray[np.float64],
           values: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """The curve as plot-coordinate strips (n x 2), broken at non-finite values and, for a
    phase, where it wraps (a step over 180 deg); values beyond the quantity's span are drawn at
    its edge; strips of one point are left out."""
    f, v = np.asarray(f_hz, dtype=float), np.asarray(values, dtype=float)
    good = np.isfinite(v) & np.isfinite(f)
    breaks = ~good
    if quantity == "phase_deg":
        jump = np.zeros(len(v), dtype=bool)
        jump[1:] = np.abs(np.diff(v)) > 180.0
        breaks |= jump
    points = np.column_stack([frame.x(f), y_of(quantity, np.clip(v, *QUANTITIES[quantity].span))])
    starts = np.flatnonzero(breaks | ~np.concatenate(([False], good[:-1])))
    out = []
    for lo, hi in zip(starts, [*starts[1:], len(v)], strict=True):
        seg = points[lo:hi][good[lo:hi]]
        if len(seg) > 1:
            out.append(seg)
    return out


def bounds(quantity: str) -> tuple[tuple[float, float], tuple[float, float]]:
    """The plot's x and y ranges with its tick labels and legend (a 2-D view's visual bounds)."""
    lo, hi = QUANTITIES[quantity].span
    return (-95.0, PLOT_W + _LEGEND_X + 95.0), (float(y_of(quantity, hi)) - 75.0,
                                                  float(y_of(quantity, lo)) + 75.0)


def axes(frame: Frame, quantity: str) -> tuple[rr.LineStrips2D, rr.Points2D]:
    """Grid lines (with the frame) over the band and the quantity's span, and tick labels: the
    frequencies below (the last one says Hz), the values left of it."""
    q = QUANTITIES[quantity]
    lo, hi = q.span
    values = np.arange(math.ceil(lo / q.step - 1e-9), math.floor(hi / q.step + 1e-9) + 1) * q.step
    freqs = frame.ticks_hz()
    top, bottom = float(y_of(quantity, hi)), float(y_of(quantity, lo))
    lines = [[[0.0, top], [PLOT_W, top], [PLOT_W, bottom], [0.0, bottom], [0.0, top]]]
    lines += [[[x, top], [x, bottom]] for x in frame.x(freqs)]
    lines += [[[0.0, y], [PLOT_W, y]] for y in y_of(quantity, values)]
    labels = [f"{f:g}" for f in freqs]
    labels[-1] += " Hz"
    positions = [[x, bottom + 22.0] for x in frame.x(freqs)]
    positions += [[-45.0, y] for y in y_of(quantity, values)]
    labels += [q.fmt.format(v + 0.0) for v in values]
    return (rr.LineStrips2D(lines, colors=[_GRID], radii=rr.Radius.ui_points(0.5)),
            rr.Points2D(positions, labels=labels, colors=[_TICK], radii=rr.Radius.ui_points(0.1),
                        show_labels=True))


def legend(quantity: str, row: int, text: str, color: Sequence[int]) -> rr.Points2D:
    """One legend entry (`text` in `color`), row `row` (0 at the top of the quantity's span)
    right of the plot: the same place in every run."""
    top = float(y_of(quantity, QUANTITIES[quantity].span[1]))
    return rr.Points2D([[PLOT_W + _LEGEND_X, top + 12.0 + row * _LEGEND_ROW]], labels=[text],
                       colors=[tuple(color)], radii=rr.Radius.ui_points(0.1), show_labels=True)
