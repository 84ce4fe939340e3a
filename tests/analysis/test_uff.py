"""analysis.uff: dataset 58 written with pyuff and read back with pyuff, as modal software would."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from analysis.campaign_data import scan_campaign
from analysis.study import analyze
from analysis.uff import UffError, load_cases, write_uff

pyuff = pytest.importorskip("pyuff", reason="pyuff is the UFF export's dependency")


CREATED = datetime(2026, 12, 21, 7, 45, 9, tzinfo=UTC)


def test_mean_frfs_and_coherences_read_back_with_every_field_a_modal_tool_uses(
        recorded: Path, tmp_path: Path) -> None:
    levels = analyze(scan_campaign(recorded, workers=1)).levels
    path = tmp_path / "frfs.uff"
    assert write_uff(path, levels, campaign="demo", created=CREATED) == 8
    uff = pyuff.UFF(str(path))
    assert list(uff.get_set_types()) == [58] * 8
    sets = uff.read_sets()
    expected = [(s, q, lv) for s, by_level in levels.items() for q, lv in by_level.items()]
    assert len({s for s, _, _ in expected}) == 2  # safe and damaged sets must not look alike
    for i, (scenario, level_n, level) in enumerate(expected):
        frf, coherence = sets[2 * i], sets[2 * i + 1]
        # function types of dataset 58: 4 FRF, 6 coherence (9 would be a PSD)
        assert (frf["func_type"], coherence["func_type"]) == (4, 6)
        assert frf["func_id"] == 2 * i + 1 and coherence["func_id"] == 2 * i + 2
        # one load case per scenario and level, shared by that level's FRF and coherence
        assert frf["load_case_id"] == coherence["load_case_id"] == i + 1
        assert frf["ver_num"] == 0  # a mean over repetitions
        assert frf["id1"] == (f"rig H1 FRF displacement {scenario} Q0={level_n:g} N, mean of "
                              f"{level.n_used} runs")
        assert frf["id2"] == (f"campaign demo scenario {scenario} level {level_n:g} N load case "
                              f"{i + 1}")
        assert frf["id3"] == "21-Dec-26 07:45:09"  # ID line 3: DD-MMM-YY HH:MM:SS
        assert frf["id4"] == (f"repetitions={level.n_used} estimator=H1 response=displacement "
                              f"node=driven")
        assert (frf["rsp_node"], frf["rsp_dir"], frf["ref_node"], frf["ref_dir"]) == (1, 3, 1, 3)
        assert (frf["abscissa_spec_data_type"], frf["ordinate_spec_data_type"],
                frf["orddenom_spec_data_type"]) == (18, 8, 13)
        assert (frf["ordinate_len_unit_exp"], frf["orddenom_force_unit_exp"]) == (1, 1)
        assert (frf["abscissa_axis_units_lab"], frf["ordinate_axis_units_lab"],
                frf["orddenom_axis_units_lab"]) == ("Hz", "m", "N")
        assert coherence["ordinate_axis_units_lab"] == "1"
        # even spacing written as even: minimum and increment, no abscissa per value
        step = level.f_hz[1] - level.f_hz[0]
        assert frf["abscissa_spacing"] == coherence["abscissa_spacing"] == 1
        assert frf["abscissa_min"] == pytest.approx(level.f_hz[0], abs=1e-9)
        assert frf["abscissa_inc"] == pytest.approx(step, rel=1e-5)
        np.testing.assert_allclose(frf["x"], level.f_hz, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(frf["data"], level.mean, rtol=1e-10)
        np.testing.assert_allclose(coherence["data"], level.coherence, rtol=1e-5)


def test_per_run_frfs_follow_their_level_with_the_repetition_as_sequence(recorded: Path,
                                                                        tmp_path: Path) -> None:
    result = analyze(scan_campaign(recorded, workers=1))
    path = tmp_path / "runs.uff"
    used = [r for r in result.runs if r.used]
    n = write_uff(path, result.levels, coherence=False, runs=result.runs, created=CREATED)
    assert n == 4 + len(used)
    sets = pyuff.UFF(str(path)).read_sets()
    cases = load_cases(result.levels)
    for r in used:
        match = [s for s in sets if s["load_case_id"] == cases[(r.scenario, r.level_n)]
                 and s["ver_num"] == r.repetition]
        assert len(match) == 1 and match[0]["id1"].endswith(f"run {r.run_id}")
        np.testing.assert_allclose(match[0]["data"], r.estimate.h, rtol=1e-10)


def test_frfs_only(recorded: Path, tmp_path: Path) -> None:
    levels = analyze(scan_campaign(recorded, workers=1)).levels
    assert write_uff(tmp_path / "f.uff", levels, estimator="H2", coherence=False) == 4
    sets = pyuff.UFF(str(tmp_path / "f.uff")).read_sets()
    assert [s["func_type"] for s in sets] == [4] * 4 and "estimator=H2" in sets[0]["id4"]


@pytest.mark.parametrize(("case", "match"), [
    ("exists", r"path: expected a new file \(UFF files are appended to\), got existing"),
    ("empty", r"levels: expected at least one scenario level with a mean FRF, got none"),
])
def test_bad_input_is_refused(tmp_path: Path, case: str, match: str) -> None:
    path = tmp_path / "f.uff"
    if case == "exists":
        path.write_text("")
    with pytest.raises(UffError, match=match):
        write_uff(path, {} if case == "empty" else {"safe": {}})
    assert not path.exists() or case == "exists"
