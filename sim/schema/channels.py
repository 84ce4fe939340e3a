"""The channel table, one owner: what each measured channel is, where, with which sensor.

A campaign's `channels:` (docs/campaign-files.md, "Channels") lists every channel the rig
records: the reference force the loop controls and any number of responses. Each channel:

    name         unique, [A-Za-z][A-Za-z0-9_-]*; its column in the run file is `column(channel)`
    quantity     force, displacement, velocity, acceleration or voltage
    unit         the unit its levels and its sensor's figures are given in (`UNITS[quantity]`);
                 the run file keeps every column in SI (`SI_UNITS`)
    node         where it measures: a mass of the plant (sim), a name of the structure (real rig)
    direction    +X, -X, +Y, -Y, +Z or -Z: the sensor's axis at the node
    input        what gives the value: `load_cell` (the reference force), `encoder` (the driven
                 point's displacement), `model` (sim: the plant's state at `node` through a
                 simulated sensor of `resolution` and `noise`, in `unit`)
    reference    true for the one force channel the loop controls
    sensor       {make, model, serial};  sensitivity {value > 0, unit};  calibration {date, due}
    warning, abort   peak |value| levels in `unit`: a warning marks the run, an abort ramps it
                 down naming the channel (abort >= warning); each a number, or a curve over the
                 chirp's instantaneous frequency (`LevelCurve`: {curve: [[f_hz, level], ...]})

The run file (format version 2) keeps the whole table as JSON in `/start/channels` and one column
per channel; a version-1 file has `DEFAULT_TABLE` (force and displacement, no sensor records).
"""

from __future__ import annotations

import bisect
import datetime
import json
from collections.abc import Sequence
from typing import Annotated, Literal

from pydantic import Discriminator, Field, Tag, model_validator

from sim.schema.configfile import KeyProblems, StrictModel

__all__ = ["DEFAULT_TABLE", "INPUTS_SIM", "SI_UNITS", "UNITS", "Calibration", "Channel",
           "LevelCurve", "Quantity", "Sensitivity", "Sensor", "column", "level_at", "lowest_level",
           "per_newton", "responses", "table_from_json", "table_json", "validate_table"]

Quantity = Literal["force", "displacement", "velocity", "acceleration", "voltage"]
SI_UNITS: dict[str, str] = {"force": "N", "displacement": "m", "velocity": "m/s",
                            "acceleration": "m/s^2", "voltage": "V"}
"""The unit of each quantity's column in the run file."""
UNITS: dict[str, dict[str, float]] = {
    "force": {"N": 1.0, "kN": 1e3},
    "displacement": {"m": 1.0, "mm": 1e-3, "um": 1e-6},
    "velocity": {"m/s": 1.0, "mm/s": 1e-3},
    "acceleration": {"m/s^2": 1.0, "g": 9.80665},
    "voltage": {"V": 1.0, "mV": 1e-3},
}
"""The units a channel may be given in, per quantity, and each one's size in SI."""
INPUTS_SIM = ("load_cell", "encoder", "model")
"""What gives a channel's value on the simulated rig."""

Name = Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_-]*$", max_length=32)]
Text = Annotated[str, Field(max_length=128)]
Level = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class Sensor(StrictModel):
    """The transducer: who made it, which model, its serial number."""

    make: Text = ""
    model: Text = ""
    serial: Text = ""


class Sensitivity(StrictModel):
    """The sensor's sensitivity: a value > 0 in `unit` (e.g. 2.25 mV/N, 10.2 mV/(m/s^2))."""

    value: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    unit: Annotated[str, Field(min_length=1, max_length=32)]


class Calibration(StrictModel):
    """When the sensor was calibrated and when it is due again (ISO dates)."""

    date: datetime.date
    due: datetime.date

    @model_validator(mode="after")
    def _due_after(self) -> Calibration:
        if self.due < self.date:
            raise KeyProblems([(("due",), f"expected a date on or after the calibration's "
                                          f"{self.date.isoformat()}", self.due.isoformat())])
        return self


class LevelCurve(StrictModel):
    """A warning or abort level over the chirp's instantaneous frequency: `curve` points
    [f_hz, level] (Hz >= 0 strictly ascending, level > 0 in the channel's unit), linear between
    them and the end points' levels beyond them (a sine controller's abort profile)."""

    curve: Annotated[tuple[tuple[NonNegative, Level], ...], Field(min_length=2, max_length=256)]

    @model_validator(mode="after")
    def _ascending(self) -> LevelCurve:
        for i in range(1, len(self.curve)):
            if self.curve[i][0] <= self.curve[i - 1][0]:
                raise KeyProblems([(("curve", i, 0), f"expected frequencies in ascending order "
                                    f"(after {self.curve[i - 1][0]:g} Hz)", self.curve[i][0])])
        return self

    def at(self, f_hz: float) -> float:
        """The level at `f_hz` (Hz), in the channel's unit."""
        points = self.curve
        i = bisect.bisect_right(points, f_hz, key=lambda p: p[0])
        if i == 0:
            return points[0][1]
        if i == len(points):
            return points[-1][1]
        (f0, a), (f1, b) = points[i - 1], points[i]
        return a + (b - a) * (f_hz - f0) / (f1 - f0)


LevelSpec = Annotated[
    Annotated[Level, Tag("Peak")] | Annotated[LevelCurve, Tag("LevelCurve")],
    Discriminator(lambda v: "LevelCurve" if isinstance(v, dict | LevelCurve) else "Peak")]
"""A warning or abort level: a number (the peak |value|) or a `LevelCurve` (a mapping); the
errors are those of the one the value is (the tags are not keys of the file)."""


def level_at(level: LevelSpec, f_hz: float) -> float:
    """A level (a number or a `LevelCurve`) at `f_hz` (Hz), in its channel's unit."""
    return level if isinstance(level, float | int) else level.at(f_hz)


def lowest_level(level: LevelSpec) -> float:
    """The lowest value a level takes at any frequency, in its channel's unit."""
    return level if isinstance(level, float | int) else min(p[1] for p in level.curve)


def _abort_below_warning(warning: LevelSpec, abort: LevelSpec) -> float | None:
    """A frequency (Hz) where `abort` is below `warning`, None if nowhere: both are linear
    between the union of their points and constant beyond it, so those points decide."""
    points = {0.0} | {p[0] for x in (warning, abort) if isinstance(x, LevelCurve)
                      for p in x.curve}
    return next((f for f in sorted(points) if level_at(abort, f) < level_at(warning, f)), None)


class Channel(StrictModel):
    """One row of the channel table (module docstring)."""

    name: Name
    quantity: Quantity
    unit: str
    node: Annotated[str, Field(min_length=1, max_length=64)]
    direction: Annotated[str, Field(pattern=r"^[+-][XYZ]$")] = "+Z"
    input: Annotated[str, Field(min_length=1, max_length=64)] = "model"
    reference: bool = False
    sensor: Sensor = Sensor()
    sensitivity: Sensitivity | None = None
    calibration: Calibration | None = None
    warning: LevelSpec | None = None
    abort: LevelSpec | None = None
    resolution: NonNegative = 0.0   # model input: the sensor's step, in `unit` (0: none)
    noise: NonNegative = 0.0        # model input: white noise, RMS in `unit`

    @model_validator(mode="after")
    def _consistent(self) -> Channel:
        problems: list[tuple[tuple[str | int, ...], str, object]] = []
        if self.unit not in UNITS[self.quantity]:
            problems.append((("unit",), f"expected a unit of {self.quantity} "
                             f"({', '.join(UNITS[self.quantity])})", self.unit))
        if self.reference and self.quantity != "force":
            problems.append((("reference",), "expected the reference on a force channel (the "
                             f"loop controls a force), this one is {self.quantity}", True))
        below = (None if self.warning is None or self.abort is None
                 else _abort_below_warning(self.warning, self.abort))
        if below is not None:
            assert self.warning is not None and self.abort is not None
            where = "" if isinstance(self.warning, float | int) and isinstance(
                self.abort, float | int) else f" at {below:g} Hz"
            problems.append((("abort",), f"expected an abort level >= the warning level "
                             f"{level_at(self.warning, below):g} {self.unit}{where}",
                             level_at(self.abort, below)))
        if problems:
            raise KeyProblems(problems)
        return self

    @property
    def scale(self) -> float:
        """The size of one `unit` in SI."""
        return UNITS[self.quantity][self.unit]

    @property
    def si_unit(self) -> str:
        """The unit of its column in the run file."""
        return SI_UNITS[self.quantity]


def validate_table(channels: Sequence[Channel]) -> list[tuple[tuple[str | int, ...], str, object]]:
    """The table's own problems as (key path, message, value): duplicate names, not exactly one
    reference force channel, a reference not on the load cell (or the load cell not the
    reference), two channels on one built-in input."""
    problems: list[tuple[tuple[str | int, ...], str, object]] = []
    seen: dict[str, int] = {}
    for i, c in enumerate(channels):
        if c.name in seen:
            problems.append(((i, "name"), f"duplicate channel name (also channel {seen[c.name]})",
                             c.name))
        seen.setdefault(c.name, i)
    references = [i for i, c in enumerate(channels) if c.reference]
    if len(references) != 1:
        where: tuple[str | int, ...] = (references[1], "reference") if references else ()
        problems.append((where, f"expected exactly one reference force channel "
                                f"(reference: true), got {len(references)}",
                         [channels[i].name for i in references] or None))
    for i, c in enumerate(channels):
        if c.reference != (c.input == "load_cell"):
            problems.append(((i, "input"), "expected the reference force on the load cell and "
                             "the load cell on the reference force", c.input))
    for built_in in ("load_cell", "encoder"):
        users = [i for i, c in enumerate(channels) if c.input == built_in]
        for i in users[1:]:
            problems.append(((i, "input"), f"the {built_in} is channel {users[0]}'s already",
                             built_in))
    return problems


def column(channel: Channel) -> str:
    """The channel's column in the run file's samples: the loop's `force_n` for the reference,
    `displacement_m` for the encoder, else `ch_<name>` (SI)."""
    if channel.reference:
        return "force_n"
    if channel.input == "encoder":
        return "displacement_m"
    return f"ch_{channel.name}"


def per_newton(unit: str) -> str:
    """The unit of an FRF of a quantity in `unit` against a force: `m/N`, `(m/s^2)/N`."""
    return f"{unit}/N" if "/" not in unit else f"({unit})/N"


def responses(channels: Sequence[Channel]) -> list[Channel]:
    """The channels analysed against the reference force: all but the reference, in order."""
    return [c for c in channels if not c.reference]


DEFAULT_TABLE: tuple[Channel, ...] = (
    Channel(name="force", quantity="force", unit="N", node="driven", input="load_cell",
            reference=True),
    Channel(name="displacement", quantity="displacement", unit="m", node="driven",
            input="encoder"),
)
"""A campaign without `channels:`, and every version-1 run file: the load cell's force (the
reference) and the encoder's displacement at the driven point, no sensor records."""


def table_json(channels: Sequence[Channel]) -> str:
    """The table as the run file keeps it (`/start/channels`): a JSON list, each channel's every
    field, dates as ISO text, and its `column` and `si_unit`."""
    rows = [{**c.model_dump(mode="json"), "column": column(c), "si_unit": c.si_unit}
            for c in channels]
    return json.dumps(rows, indent=1, allow_nan=False)


def table_from_json(text: str) -> tuple[Channel, ...]:
    """The table of `table_json`'s text (ValueError naming the channel when it is not one)."""
    rows = json.loads(text)
    if not isinstance(rows, list):
        raise ValueError(f"channels: expected a JSON list, got {type(rows).__name__}")
    table = []
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise ValueError(f"channels[{i}]: expected an object, got {type(row).__name__}")
        fields = {k: v for k, v in row.items() if k not in ("column", "si_unit")}
        table.append(Channel.model_validate(fields))
    return tuple(table)
