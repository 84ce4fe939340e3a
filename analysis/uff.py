"""UFF (universal file format) export of the FRFs: dataset 58, ASCII, written with pyuff.

The fields as dataset 58 defines them (the SDRC/I-DEAS text that pyuff's `dataset_58` quotes), so
that modal software files each set where it belongs:
- one load case per scenario and level (record 6 field 4, 1.. in the order of `levels`: scenario
  by scenario, level by level), the same for that level's FRF, coherence and per-run FRFs; the
  function identification number (field 2) counts the sets of the file 1..; the version or
  sequence number (field 3) is 0 for a mean over repetitions and the repetition for a run's FRF;
- response and reference (fields 5-10): each channel's node and direction from the run's channel
  table: nodes numbered 1.. in the order of their first appearance in the table, the reference
  force's node first (`node_numbers`); directions +X, +Y, +Z as 1, 2, 3 and -X, -Y, -Z as -1,
  -2, -3 (`DIRECTIONS`);
- function type 4 (frequency response function: the response's quantity over force, complex) or
  6 (coherence, real, 1), one after the other for each response channel;
- even abscissa spacing written as even (record 7: minimum and increment), frequency in Hz
  (record 8: data type 18); ordinate displacement (8, length exponent 1, "m"), velocity (11,
  "m/s"), acceleration (12, "m/s^2") or a voltage (general, 1, "V") over force (13, force exponent
  1, "N"); coherence general (1, unit "1");
- ID lines: 1 the function (`rig H1 FRF displacement safe Q0=5 N, mean of 3 runs`), 2 campaign,
  scenario, level and load case, 3 the date and time the set was made, in dataset 58's form
  `DD-MMM-YY HH:MM:SS` (UTC), 4 the repetitions used, the estimator, the response channel and its
  node's name, 5 the units and the software.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from analysis.campaign_data import RunRecord
from analysis.damage import LevelFrf
from sim.schema.channels import DEFAULT_TABLE, Channel

__all__ = ["COHERENCE_FUNCTION", "DIRECTIONS", "FRF_FUNCTION", "UffError", "load_cases",
           "node_numbers", "write_uff", "write_uff_channels"]

FRF_FUNCTION, COHERENCE_FUNCTION = 4, 6
FREQUENCY, DISPLACEMENT, VELOCITY, ACCELERATION, FORCE, GENERAL = 18, 8, 11, 12, 13, 1
DIRECTIONS = {f"{sign}{axis}": (1 if sign == "+" else -1) * code
              for axis, code in (("X", 1), ("Y", 2), ("Z", 3)) for sign in "+-"}
"""A channel's direction -> dataset 58's direction code (record 6 fields 6 and 10)."""
_ORDINATE = {"displacement": (DISPLACEMENT, "m"), "velocity": (VELOCITY, "m/s"),
             "acceleration": (ACCELERATION, "m/s^2"), "voltage": (GENERAL, "V")}
_MONTHS = ("Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec")


class UffError(ValueError):
    """The export cannot be written; the message names the parameter, expected vs actual."""


@dataclass(frozen=True)
class _Curve:
    """One dataset to write: what it is, its load case and sequence number, and its data."""

    function: int
    load_case: int
    sequence: int
    description: str
    f_hz: NDArray[np.float64]
    data: NDArray
    repetitions: int


def load_cases(levels: Mapping[str, Mapping[float, LevelFrf]]) -> dict[tuple[str, float], int]:
    """(scenario, level_n) -> its load case number in the export, 1.. in the order of `levels`."""
    pairs = [(s, q) for s, by_level in levels.items() for q in by_level]
    return {pair: i for i, pair in enumerate(pairs, start=1)}


def node_numbers(table: Sequence[Channel]) -> dict[str, int]:
    """Node name -> its number 1.. in the export: the reference's node first, then in order."""
    nodes = [c.node for c in sorted(table, key=lambda c: not c.reference)]
    return {node: i for i, node in enumerate(dict.fromkeys(nodes), start=1)}


def write_uff(path: str | Path, levels: Mapping[str, Mapping[float, LevelFrf]], *,
              estimator: str = "H1", coherence: bool = True, runs: Iterable[RunRecord] = (),
              campaign: str = "", created: datetime | None = None) -> int:
    """Write the mean FRFs `levels` (scenario -> level_n (N) -> LevelFrf) of the driven point's
    displacement (`DEFAULT_TABLE`), each followed by its coherence (`coherence`) and by the FRFs
    of the used `runs` of that level, to a new UFF file at `path`; `created`: the sets' date
    (default now); returns the number of datasets. Every channel: `write_uff_channels`."""
    return write_uff_channels(path, {"displacement": levels}, DEFAULT_TABLE, estimator=estimator,
                              coherence=coherence, runs=runs, campaign=campaign, created=created)


def write_uff_channels(path: str | Path,
                       levels: Mapping[str, Mapping[str, Mapping[float, LevelFrf]]],
                       table: Sequence[Channel], *, estimator: str = "H1", coherence: bool = True,
                       runs: Iterable[RunRecord] = (), campaign: str = "",
                       created: datetime | None = None) -> int:
    """`write_uff` of every response channel: `levels` response name -> scenario -> level_n (N)
    -> LevelFrf, `table` the channel table naming each one's node, direction and quantity (and
    the reference's); the load cases those of the first response's levels."""
    import pyuff  # not imported with the package: only this export needs it

    path = Path(path)
    if path.exists():
        raise UffError(f"path: expected a new file (UFF files are appended to), got existing "
                       f"{path}")
    channels = {c.name: c for c in table}
    missing = [name for name in levels if name not in channels or channels[name].reference]
    if missing:
        raise UffError(f"levels: expected response channels of the table "
                       f"{[c.name for c in table if not c.reference]}, got {missing}")
    reference = next((c for c in table if c.reference), None)
    if reference is None:
        raise UffError("table: expected a reference force channel, got none")
    nodes = node_numbers(table)
    cases = load_cases(next(iter(levels.values()), {}))
    by_level: dict[tuple[str, float], list[RunRecord]] = {}
    for r in runs:
        if r.used and r.scenario is not None and r.level_n is not None:
            by_level.setdefault((r.scenario, r.level_n), []).append(r)
    curves = []
    for (scenario, level_n), case in cases.items():
        for name, by_scenario in levels.items():
            level = by_scenario.get(scenario, {}).get(level_n)
            if level is None:
                continue
            what = f"{name} {scenario} Q0={level_n:g} N"
            curves.append((channels[name], _Curve(
                FRF_FUNCTION, case, 0, f"rig {estimator} FRF {what}, mean of {level.n_used} runs",
                level.f_hz, level.mean, level.n_used)))
            if coherence:
                curves.append((channels[name], _Curve(
                    COHERENCE_FUNCTION, case, 0, f"rig coherence {what}, mean of "
                    f"{level.n_used} runs", level.f_hz, np.asarray(level.coherence, float),
                    level.n_used)))
            for r in sorted(by_level.get((scenario, level_n), []), key=lambda r: r.repetition):
                estimate = r.estimates[name]
                curves.append((channels[name], _Curve(
                    FRF_FUNCTION, case, r.repetition, f"rig {estimator} FRF {what}, run "
                    f"{r.run_id}", estimate.f_hz, estimate.h, 1)))
    if not curves:
        raise UffError("levels: expected at least one scenario level with a mean FRF, got none")
    stamp = _date(created or datetime.now(UTC))
    names = {case: pair for pair, case in cases.items()}
    sets = [_prepare(pyuff, number, c, names[c.load_case], campaign, stamp, estimator,
                     channel, reference, nodes)
            for number, (channel, c) in enumerate(curves, start=1)]
    pyuff.UFF(str(path)).write_sets(sets, mode="add")
    return len(sets)


def _prepare(pyuff: object, number: int, c: _Curve, pair: tuple[str, float], campaign: str,
             stamp: str, estimator: str, channel: Channel, reference: Channel,
             nodes: Mapping[str, int]) -> dict:
    """One dataset 58 as pyuff takes it."""
    scenario, level_n = pair
    f = np.asarray(c.f_hz, float)
    step = f[1] - f[0] if len(f) > 1 else 0.0
    even = len(f) > 1 and np.allclose(np.diff(f), step, rtol=1e-9, atol=0.0)
    frf = c.function == FRF_FUNCTION
    kind, unit = _ORDINATE[channel.quantity]
    units = {"ordinate_spec_data_type": kind, "ordinate_len_unit_exp": int(kind != GENERAL),
             "ordinate_axis_units_lab": unit, "orddenom_spec_data_type": FORCE,
             "orddenom_force_unit_exp": 1, "orddenom_axis_units_lab": "N"} if frf else {
        "ordinate_spec_data_type": GENERAL, "ordinate_axis_units_lab": "1",
        "orddenom_spec_data_type": GENERAL}
    dataset = pyuff.prepare_58(  # type: ignore[attr-defined]
        binary=0, id1=c.description,
        id2=f"campaign {campaign or '?'} scenario {scenario} level {level_n:g} N load case "
            f"{c.load_case}",
        id3=stamp, id4=f"repetitions={c.repetitions} estimator={estimator} "
                       f"response={channel.name} node={channel.node}",
        id5=f"units {unit + '/N' if frf else '1'}; written by rig",
        func_type=c.function, ver_num=c.sequence, load_case_id=c.load_case,
        rsp_node=nodes[channel.node], rsp_dir=DIRECTIONS[channel.direction],
        ref_node=nodes[reference.node], ref_dir=DIRECTIONS[reference.direction],
        data=np.asarray(c.data), x=f, abscissa_spacing=int(even),
        abscissa_inc=step if even else 0.0, abscissa_spec_data_type=FREQUENCY,
        abscissa_axis_units_lab="Hz", **units)
    dataset["func_id"] = number  # record 6 field 2 (prepare_58 has no parameter for it)
    return dataset


def _date(t: datetime) -> str:
    """Dataset 58's date and time, `DD-MMM-YY HH:MM:SS` (UTC)."""
    t = t.astimezone(UTC)
    return f"{t.day:02d}-{_MONTHS[t.month - 1]}-{t.year % 100:02d} {t:%H:%M:%S}"
