"""analysis.uff: dataset 58 written with pyuff and read back with pyuff, as modal software would."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analysis.campaign_data import scan_campaign
from analysis.study import analyze
from analysis.uff import UffError, write_uff

pyuff = pytest.importorskip("pyuff", reason="pyuff is the UFF export's dependency")


def test_mean_frfs_and_coherences_read_back(recorded: Path, tmp_path: Path) -> None:
    levels = analyze(scan_campaign(recorded, workers=1)).levels
    path = tmp_path / "frfs.uff"
    assert write_uff(path, levels) == 8
    uff = pyuff.UFF(str(path))
    assert list(uff.get_set_types()) == [58] * 8
    sets = uff.read_sets()
    expected = [(s, q, lv) for s, by_level in levels.items() for q, lv in by_level.items()]
    for i, (scenario, level_n, level) in enumerate(expected):
        frf, coherence = sets[2 * i], sets[2 * i + 1]
        assert (frf["func_type"], coherence["func_type"]) == (4, 9)
        assert frf["id1"] == f"rig {scenario} {level_n:g} N" and frf["id2"] == scenario
        assert frf["id4"] == f"repetitions={level.n_used}" and frf["id5"] == "estimator H1"
        assert frf["load_case_id"] == list(levels[scenario]).index(level_n) + 1
        assert (frf["rsp_node"], frf["rsp_dir"], frf["ref_node"], frf["ref_dir"]) == (1, 1, 1, 1)
        assert (frf["abscissa_spec_data_type"], frf["ordinate_spec_data_type"],
                frf["orddenom_spec_data_type"]) == (18, 8, 13)
        assert (frf["ordinate_len_unit_exp"], frf["orddenom_force_unit_exp"]) == (1, 1)
        assert (frf["ordinate_axis_units_lab"], frf["orddenom_axis_units_lab"]) == ("m", "N")
        np.testing.assert_allclose(frf["x"], level.f_hz, rtol=1e-5)
        np.testing.assert_allclose(frf["data"], level.mean, rtol=1e-10)
        np.testing.assert_allclose(coherence["data"], level.coherence, rtol=1e-5)


def test_frfs_only(recorded: Path, tmp_path: Path) -> None:
    levels = analyze(scan_campaign(recorded, workers=1)).levels
    assert write_uff(tmp_path / "f.uff", levels, estimator="H2", coherence=False) == 4
    sets = pyuff.UFF(str(tmp_path / "f.uff")).read_sets()
    assert [s["func_type"] for s in sets] == [4] * 4 and sets[0]["id5"] == "estimator H2"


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
