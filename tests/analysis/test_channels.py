"""Several response channels: the run file's table, an FRF per channel against the force, damage
found at the channel near it and not at the others, the JSON rows, the UFF export, the CLI.

The campaign (`rig.testing.campaign`): the driven point's SDOF (3.18 Hz) and three response
nodes, each an SDOF of its own: `tip` (displacement, 6000 N/m, 3.90 Hz), `mid` (velocity,
9000 N/m) and `far` (acceleration, 2500 N/m); `crack` lowers the tip's stiffness by 10 % and
nothing else.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from analysis.campaign_data import RunSettings, scan_campaign
from analysis.dataset import RunFileError, read_run
from analysis.report import render_html, summary
from analysis.study import StudyResult, analyze
from rig.stimulus.excitation import ChirpConfig
from rig.testing.campaign import FakeResponse, FakeScenario, analytic_response, record_campaign

TIP = FakeResponse("tip", node="tip", stiffness_n_per_m=6000.0, noise=1e-4)
MID = FakeResponse("mid", node="mid", quantity="velocity", direction="-Y",
                   stiffness_n_per_m=9000.0, noise=1e-3)
# an accelerometer on a well-damped mode (zeta 19 %): a lightly damped accelerance peak this low
# under this fast a chirp has a Welch coherence of 0.68 without any noise (zeta 6 %) and is not
# fitted (`analysis.modes.MIN_COHERENCE`, docs/frf-and-damage.md)
FAR = FakeResponse("far", node="far", quantity="acceleration", direction="+X",
                   stiffness_n_per_m=2500.0, damping_n_s_per_m=60.0, noise=1e-2)
SAFE = FakeScenario("safe", damaged=False, responses=(TIP, MID, FAR))
CRACK = FakeScenario("crack", damaged=True, responses=(TIP.scaled(0.9), MID, FAR))
CHIRP = ChirpConfig(f_start_hz=0.0, f_stop_hz=10.0, duration_s=40.0, fade_in_s=1.0,
                    fade_out_s=1.0)
ANALYSIS = {"band_hz": [1.0, 7.0], "confidence": 0.9973, "resolution_hz": 0.25}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("channels") / "fake"
    record_campaign(root, [SAFE, CRACK], [5.0], 4, noise=(5e-3, 1e-4), cycle_s=5e-3,
                    chirp=CHIRP, analysis=ANALYSIS, friction_force_n=2.0)
    return root


@pytest.fixture(scope="module")
def result(campaign: Path) -> StudyResult:
    return analyze(scan_campaign(campaign, workers=1))


def test_a_version_2_file_holds_the_table_and_a_column_per_channel(campaign: Path) -> None:
    run = read_run(next(campaign.rglob("rep01.h5")))
    assert run.format_version == 2
    assert [c.name for c in run.channels] == ["force", "displacement", "tip", "mid", "far"]
    assert run.columns[-3:] == ("ch_tip", "ch_mid", "ch_far")
    assert [run.unit(c) for c in run.columns[-3:]] == ["m", "m/s", "m/s^2"]


def test_each_channel_s_frf_is_its_own_transfer_function(campaign: Path) -> None:
    """H1 of each channel against the force within 5 % of its plant's (j w)^p / (k - m w^2 + j c
    w) over 1-7 Hz (median; the zero-order hold's half cycle delay is a phase only)."""
    record = scan_campaign(campaign, workers=1).used()["safe"][5.0][0]
    for response in (TIP, MID, FAR):
        est = record.estimates[response.name]
        band = (est.f_hz >= 1.0) & (est.f_hz <= 7.0)
        ratio = np.abs(est.h[band]) / np.abs(analytic_response(response, est.f_hz[band]))
        assert np.median(np.abs(ratio - 1)) < 0.05, response.name
    assert record.estimate is record.estimates["displacement"]


def test_the_damage_is_found_at_the_channel_near_it_only(result: StudyResult) -> None:
    assert [c.name for c in result.responses] == ["displacement", "tip", "mid", "far"]
    [decision] = result.decisions
    assert decision.detected and decision.detected_by == ("tip",)
    eps = {d.response: d.error for d in result.detections}
    assert eps["tip"] > 10 * result.per_channel_threshold
    assert max(eps["displacement"], eps["mid"], eps["far"]) < 2.0
    assert result.per_channel_confidence == pytest.approx(0.9973 ** 0.25)
    assert all(d.threshold == result.per_channel_threshold for d in result.detections)
    # the tip's mode moved down by sqrt(0.9): 3.898 -> 3.698 Hz; the driven point's did not
    modes = {(m.scenario, m.response): m.frequency_hz for m in result.modes}
    assert modes[("safe", "tip")] == pytest.approx(3.898, abs=0.03)
    assert modes[("crack", "tip")] == pytest.approx(3.698, abs=0.03)
    assert modes[("crack", "displacement")] == pytest.approx(modes[("safe", "displacement")],
                                                             abs=0.01)
    # the accelerometer's mode is its SDOF's: f = sqrt(k/m) / 2 pi, zeta = c / (2 sqrt(k m))
    (far,) = [m for m in result.modes if (m.scenario, m.response) == ("safe", "far")]
    assert far.frequency_hz == pytest.approx(math.sqrt(250.0) / (2 * math.pi), rel=2e-3)
    assert far.damping_ratio == pytest.approx(60.0 / (2 * math.sqrt(25_000.0)), rel=1e-2)


def test_the_json_rows_name_the_response(result: StudyResult) -> None:
    doc = json.loads(json.dumps(summary(result), allow_nan=False))
    assert [d["response"] for d in doc["detections"]] == ["displacement", "tip", "mid", "far"]
    assert doc["frfs"]["crack"]["5"]["response"] == "displacement"
    assert doc["frfs"]["crack"]["5"]["unit"] == "m/N"
    assert doc["frfs_by_response"]["mid"]["safe"]["5"]["unit"] == "(m/s)/N"
    assert {m["response"] for m in doc["modes"]} >= {"displacement", "tip", "mid"}
    [decision] = doc["decisions"]
    assert decision["correction"] == "sidak" and decision["detected_by"] == ["tip"]
    assert [c["response"] for c in decision["channels"]] == ["displacement", "tip", "mid", "far"]
    assert decision["per_channel_threshold"] == pytest.approx(3.40, abs=0.01)
    assert [(r["name"], r["node"], r["direction"], r["primary"]) for r in doc["responses"]] == [
        ("displacement", "driven", "+Z", True), ("tip", "tip", "+Z", False),
        ("mid", "mid", "-Y", False), ("far", "far", "+X", False)]
    page = render_html(result)
    assert "id='frf-crack-tip'" in page and "id='frf-crack'" in page and "Šidák" in page
    assert all(f"id='coherence{a}'" in page for a in ("", "-tip", "-mid", "-far"))


def test_the_uff_export_writes_each_channel_s_node_direction_and_units(
        result: StudyResult, tmp_path: Path) -> None:
    import pyuff

    from analysis.uff import load_cases, write_uff_channels

    table = next(r for r in result.runs if r.used).channels
    n = write_uff_channels(tmp_path / "x.uff", result.channel_levels, table, coherence=False)
    sets = pyuff.UFF(str(tmp_path / "x.uff")).read_sets()
    assert n == len(sets) == 2 * 4  # 2 load cases x 4 responses
    seen = {(s["rsp_node"], s["rsp_dir"], s["ordinate_spec_data_type"],
             s["ordinate_axis_units_lab"].strip(), s["ref_node"], s["ref_dir"]) for s in sets}
    # nodes: driven 1 (the reference's), tip 2, mid 3, far 4
    assert seen == {(1, 3, 8, "m", 1, 3), (2, 3, 8, "m", 1, 3), (3, -2, 11, "m/s", 1, 3),
                    (4, 1, 12, "m/s^2", 1, 3)}
    case = load_cases(result.levels)[("crack", 5.0)]
    tip = next(s for s in sets if s["rsp_node"] == 2 and s["load_case_id"] == case)
    np.testing.assert_allclose(tip["data"], result.channel_levels["tip"]["crack"][5.0].mean,
                               rtol=1e-6)


def test_rig_analyze_exports_every_channel_to_uff_mat_and_csv(campaign: Path,
                                                              result: StudyResult,
                                                              tmp_path: Path) -> None:
    """`--uff --per-run --mat --tables`: each response channel's FRFs with its node, direction
    and unit, read back with pyuff, scipy and the csv module."""
    import pyuff
    from scipy.io import loadmat

    from rig.cli.app import app

    out = CliRunner().invoke(app, ["analyze", str(campaign), "--out", str(tmp_path / "a"),
                                   "--uff", str(tmp_path / "f.uff"), "--per-run",
                                   "--mat", str(tmp_path / "f.mat"),
                                   "--tables", str(tmp_path / "t")])
    assert out.exit_code == 0, out.output
    sets = pyuff.UFF(str(tmp_path / "f.uff")).read_sets()
    frfs = [s for s in sets if s["func_type"] == 4 and s["ver_num"] == 0]
    assert {(s["rsp_node"], s["rsp_dir"]) for s in frfs} == {(1, 3), (2, 3), (3, -2), (4, 1)}
    per_run = [s for s in sets if s["func_type"] == 4 and s["ver_num"] > 0]
    assert len(per_run) == 4 * 2 * 4  # responses x scenarios x repetitions
    mat = loadmat(tmp_path / "f.mat", squeeze_me=True, simplify_cells=True)
    got = {(f["response"], f["frf_unit"], f["scenario"]): f["h"] for f in mat["frfs"]}
    assert set(got) == {(r, u, s) for r, u in (("displacement", "m/N"), ("tip", "m/N"),
                                              ("mid", "(m/s)/N"), ("far", "(m/s^2)/N"))
                        for s in ("safe", "crack")}
    np.testing.assert_array_equal(got[("far", "(m/s^2)/N", "crack")],
                                  result.channel_levels["far"]["crack"][5.0].mean)
    assert {d["response"] for d in mat["detections"]} == {"displacement", "tip", "mid", "far"}
    with (tmp_path / "t" / "frfs.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    tip = [r for r in rows if (r["response"], r["scenario"]) == ("tip", "crack")]
    np.testing.assert_array_equal([float(r["h_real"]) + 1j * float(r["h_imag"]) for r in tip],
                                  result.channel_levels["tip"]["crack"][5.0].mean)
    with (tmp_path / "t" / "detections.csv").open(newline="") as f:
        detections = list(csv.DictReader(f))
    assert [(d["response"], d["detected"]) for d in detections] == [
        (d.response, str(d.detected)) for d in result.detections]


def test_response_restricts_the_channels(campaign: Path) -> None:
    data = scan_campaign(campaign, RunSettings(responses=("far",)), workers=1)
    only = analyze(data)
    assert [c.name for c in only.responses] == ["far"] and only.primary == "far"
    assert only.per_channel_threshold == pytest.approx(only.threshold)
    assert not only.decisions[0].detected  # the far channel does not see the crack


def test_the_cli_names_an_unknown_response_and_the_channels(campaign: Path,
                                                            tmp_path: Path) -> None:
    from rig.cli.app import app

    out = CliRunner().invoke(app, ["analyze", str(campaign), "--out", str(tmp_path),
                                   "--response", "tip", "--response", "nope"])
    assert out.exit_code == 2, out.output
    assert "'nope'" in out.output and "displacement, tip, mid, far" in out.output
    ok = CliRunner().invoke(app, ["analyze", str(campaign), "--out", str(tmp_path / "a"),
                                  "--response", "tip", "--json", str(tmp_path / "a.json")])
    assert ok.exit_code == 0, ok.output
    doc = json.loads((tmp_path / "a.json").read_text())
    assert [r["name"] for r in doc["responses"]] == ["tip"] and doc["decisions"][0]["detected"]


@pytest.mark.parametrize(("table", "match"), [
    ("not json", r"start/channels: "),
    ('[{"name": "f", "quantity": "force", "unit": "N", "node": "a"}]',
     r"start/channels: expected exactly one reference force channel"),
    ('[{"name": "f", "quantity": "force", "unit": "kg", "node": "a", "reference": true}]',
     r"start/channels: .*unit"),
])
def test_a_bad_table_is_refused_naming_the_file_and_key(campaign: Path, tmp_path: Path,
                                                        table: str, match: str) -> None:
    path = tmp_path / "run.h5"
    path.write_bytes(next(campaign.rglob("rep01.h5")).read_bytes())
    with h5py.File(path, "r+") as f:
        del f["start/channels"]
        f.create_dataset("start/channels", data=table, dtype=h5py.string_dtype())
    with pytest.raises(RunFileError, match=rf"run\.h5: {match}"):
        read_run(path)
