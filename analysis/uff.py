"""UFF (universal file format) export of the mean FRFs: dataset 58, ASCII, written with pyuff.

One dataset 58 per scenario and level, in the order of `result.levels`: function type 4 (frequency
response function), abscissa frequency in Hz (specific data type 18), ordinate displacement
(8, length exponent 1) over force (denominator 13, force exponent 1), i.e. m/N, complex, at the
driving point (response and reference node 1, direction +X). With `coherence=True` each FRF is
followed by its mean coherence (function type 9, real). ID lines: 1 `rig <scenario> <Q0> N`,
2 the scenario, 3 the level `Q0=<N>`, 4 `repetitions=<n>`, 5 the estimator; the load case number
is the level's 1-based index within its scenario.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from analysis.damage import LevelFrf

__all__ = ["UffError", "write_uff"]

FRF_FUNCTION, COHERENCE_FUNCTION = 4, 9
FREQUENCY, DISPLACEMENT, FORCE, GENERAL = 18, 8, 13, 1


class UffError(ValueError):
    """The export cannot be written; the message names the parameter, expected vs actual."""


def write_uff(path: str | Path, levels: Mapping[str, Mapping[float, LevelFrf]], *,
              estimator: str = "H1", coherence: bool = True) -> int:
    """Write the mean FRFs `levels` (scenario -> level_n (N) -> LevelFrf) to a new UFF file at
    `path`; returns the number of datasets written."""
    import pyuff  # not imported with the package: only this export needs it

    path = Path(path)
    if path.exists():
        raise UffError(f"path: expected a new file (UFF files are appended to), got existing "
                       f"{path}")
    sets = []
    for scenario, by_level in levels.items():
        for index, (level_n, level) in enumerate(by_level.items(), start=1):
            ids = {"id1": f"rig {scenario} {level_n:g} N", "id2": scenario,
                   "id3": f"Q0={level_n:g} N", "id4": f"repetitions={level.n_used}",
                   "id5": f"estimator {estimator}"}
            sets.append(pyuff.prepare_58(
                binary=0, **ids, func_type=FRF_FUNCTION, load_case_id=index,
                rsp_node=1, rsp_dir=1, ref_node=1, ref_dir=1, data=np.asarray(level.mean),
                x=np.asarray(level.f_hz), abscissa_spec_data_type=FREQUENCY,
                abscissa_axis_units_lab="Hz", ordinate_spec_data_type=DISPLACEMENT,
                ordinate_len_unit_exp=1, ordinate_axis_units_lab="m",
                orddenom_spec_data_type=FORCE, orddenom_force_unit_exp=1,
                orddenom_axis_units_lab="N"))
            if coherence:
                sets.append(pyuff.prepare_58(
                    binary=0, **{**ids, "id1": f"rig {scenario} {level_n:g} N coherence"},
                    func_type=COHERENCE_FUNCTION, load_case_id=index, rsp_node=1, rsp_dir=1,
                    ref_node=1, ref_dir=1, data=np.asarray(level.coherence, dtype=float),
                    x=np.asarray(level.f_hz), abscissa_spec_data_type=FREQUENCY,
                    abscissa_axis_units_lab="Hz", ordinate_spec_data_type=GENERAL,
                    ordinate_axis_units_lab="1", orddenom_spec_data_type=GENERAL))
    if not sets:
        raise UffError("levels: expected at least one scenario level with a mean FRF, got none")
    pyuff.UFF(str(path)).write_sets(sets, mode="add")
    return len(sets)
