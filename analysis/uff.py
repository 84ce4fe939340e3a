"""UFF (universal file format) export of the FRFs: dataset 58, ASCII, written with pyuff.

The fields as dataset 58 defines them (the SDRC/I-DEAS text that pyuff's `dataset_58` quotes), so
that modal software files each set where it belongs:
- one load case per scenario and level (record 6 field 4, 1.. in the order of `levels`: scenario
  by scenario, level by level), the same for that level's FRF, coherence and per-run FRFs; the
  function identification number (field 2) counts the sets of the file 1..; the version or
  sequence number (field 3) is 0 for a mean over repetitions and the repetition for a run's FRF;
- response and reference: the driving point, node 1, +X (fields 5-10);
- function type 4 (frequency response function: displacement over force, m/N, complex) or 6
  (coherence, real, 1);
- even abscissa spacing written as even (record 7: minimum and increment), frequency in Hz
  (record 8: data type 18); ordinate displacement (8, length exponent 1, "m") over force (13,
  force exponent 1, "N"); coherence general (1, unit "1");
- ID lines: 1 the function (`rig H1 FRF safe Q0=5 N, mean of 3 runs`), 2 campaign, scenario,
  level and load case, 3 the date and time the set was made, in dataset 58's form `DD-MMM-YY
  HH:MM:SS` (UTC), 4 the repetitions used and the estimator, 5 the units and the software.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from analysis.campaign_data import RunRecord
from analysis.damage import LevelFrf

__all__ = ["COHERENCE_FUNCTION", "FRF_FUNCTION", "UffError", "load_cases", "write_uff"]

FRF_FUNCTION, COHERENCE_FUNCTION = 4, 6
FREQUENCY, DISPLACEMENT, FORCE, GENERAL = 18, 8, 13, 1
DRIVING_POINT = (1, 1)  # node 1, direction +X translation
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


def write_uff(path: str | Path, levels: Mapping[str, Mapping[float, LevelFrf]], *,
              estimator: str = "H1", coherence: bool = True, runs: Iterable[RunRecord] = (),
              campaign: str = "", created: datetime | None = None) -> int:
    """Write the mean FRFs `levels` (scenario -> level_n (N) -> LevelFrf), each followed by its
    coherence (`coherence`) and by the FRFs of the used `runs` of that level, to a new UFF file
    at `path`; `created`: the sets' date (default now); returns the number of datasets."""
    import pyuff  # not imported with the package: only this export needs it

    path = Path(path)
    if path.exists():
        raise UffError(f"path: expected a new file (UFF files are appended to), got existing "
                       f"{path}")
    cases = load_cases(levels)
    by_level: dict[tuple[str, float], list[RunRecord]] = {}
    for r in runs:
        if r.used and r.scenario is not None and r.level_n is not None:
            by_level.setdefault((r.scenario, r.level_n), []).append(r)
    curves = []
    for (scenario, level_n), case in cases.items():
        level = levels[scenario][level_n]
        what = f"{scenario} Q0={level_n:g} N"
        curves.append(_Curve(FRF_FUNCTION, case, 0, f"rig {estimator} FRF {what}, mean of "
                             f"{level.n_used} runs", level.f_hz, level.mean, level.n_used))
        if coherence:
            curves.append(_Curve(COHERENCE_FUNCTION, case, 0, f"rig coherence {what}, mean of "
                                 f"{level.n_used} runs", level.f_hz,
                                 np.asarray(level.coherence, float), level.n_used))
        for r in sorted(by_level.get((scenario, level_n), []), key=lambda r: r.repetition):
            assert r.estimate is not None
            curves.append(_Curve(FRF_FUNCTION, case, r.repetition, f"rig {estimator} FRF {what}, "
                                 f"run {r.run_id}", r.estimate.f_hz, r.estimate.h, 1))
    if not curves:
        raise UffError("levels: expected at least one scenario level with a mean FRF, got none")
    stamp = _date(created or datetime.now(UTC))
    names = {case: pair for pair, case in cases.items()}
    sets = [_prepare(pyuff, number, c, names[c.load_case], campaign, stamp, estimator)
            for number, c in enumerate(curves, start=1)]
    pyuff.UFF(str(path)).write_sets(sets, mode="add")
    return len(sets)


def _prepare(pyuff: object, number: int, c: _Curve, pair: tuple[str, float], campaign: str,
             stamp: str, estimator: str) -> dict:
    """One dataset 58 as pyuff takes it."""
    scenario, level_n = pair
    f = np.asarray(c.f_hz, float)
    step = f[1] - f[0] if len(f) > 1 else 0.0
    even = len(f) > 1 and np.allclose(np.diff(f), step, rtol=1e-9, atol=0.0)
    frf = c.function == FRF_FUNCTION
    units = {"ordinate_spec_data_type": DISPLACEMENT, "ordinate_len_unit_exp": 1,
             "ordinate_axis_units_lab": "m", "orddenom_spec_data_type": FORCE,
             "orddenom_force_unit_exp": 1, "orddenom_axis_units_lab": "N"} if frf else {
        "ordinate_spec_data_type": GENERAL, "ordinate_axis_units_lab": "1",
        "orddenom_spec_data_type": GENERAL}
    dataset = pyuff.prepare_58(  # type: ignore[attr-defined]
        binary=0, id1=c.description,
        id2=f"campaign {campaign or '?'} scenario {scenario} level {level_n:g} N load case "
            f"{c.load_case}",
        id3=stamp, id4=f"repetitions={c.repetitions} estimator={estimator}",
        id5=f"units {'m/N' if frf else '1'}; written by rig",
        func_type=c.function, ver_num=c.sequence, load_case_id=c.load_case,
        rsp_node=DRIVING_POINT[0], rsp_dir=DRIVING_POINT[1], ref_node=DRIVING_POINT[0],
        ref_dir=DRIVING_POINT[1], data=np.asarray(c.data), x=f, abscissa_spacing=int(even),
        abscissa_inc=step if even else 0.0, abscissa_spec_data_type=FREQUENCY,
        abscissa_axis_units_lab="Hz", **units)
    dataset["func_id"] = number  # record 6 field 2 (prepare_58 has no parameter for it)
    return dataset


def _date(t: datetime) -> str:
    """Dataset 58's date and time, `DD-MMM-YY HH:MM:SS` (UTC)."""
    t = t.astimezone(UTC)
    return f"{t.day:02d}-{_MONTHS[t.month - 1]}-{t.year % 100:02d} {t:%H:%M:%S}"
