"""analysis.planned: the plan file round trip and its checks, predicted beside measured on the
shared fake campaign (bolt missed at 0.5 N, detected at 5 N), the report's table and JSON."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from analysis.campaign_data import scan_campaign
from analysis.damage import Detection
from analysis.planned import (
    PlanFileError,
    PlanMismatch,
    compare,
    plan_document,
    read_plan,
    write_plan,
)
from analysis.report import render_html, summary
from analysis.study import StudyResult, analyze


@pytest.fixture(scope="module")
def result(recorded: Path) -> StudyResult:
    return analyze(scan_campaign(recorded, workers=1))


def _plan(tmp_path: Path, levels: tuple[float, ...] = (0.5, 5.0), **campaign: object) -> Path:
    """A plan that predicts the bolt detected at every level (wrong at 0.5 N), eps 4 and 9."""
    detections = [Detection("bolt", q, 2.0 / q, eps, 3.0, True, 6, 6, 1e-6 * q)
                  for q, eps in zip(levels, (4.0, 9.0), strict=False)]
    fields = {"name": "fake", "identity": "fake:abc", "scenarios": ["safe", "bolt"],
              "reference": "safe", "levels_n": list(levels), **campaign}
    path = tmp_path / "plan.json"
    write_plan(plan_document(detections, seeds=6, threshold=3.0, confidence=0.9973,
                             band_hz=(1.0, 7.0), **fields), path)  # type: ignore[arg-type]
    return path


def test_the_plan_file_round_trips(tmp_path: Path) -> None:
    plan = read_plan(_plan(tmp_path))
    assert (plan.name, plan.reference, plan.seeds, plan.band_hz) == ("fake", "safe", 6,
                                                                    (1.0, 7.0))
    assert plan.levels_n == (0.5, 5.0)
    assert plan.detections[1] == Detection("bolt", 5.0, 0.4, 9.0, 3.0, True, 6, 6, 1e-6 * 5.0)


def test_predicted_beside_measured_counts_the_agreeing_decisions(result: StudyResult,
                                                                 tmp_path: Path) -> None:
    measured = {d.level_n: d for d in result.detections}
    assert not measured[0.5].detected and measured[5.0].detected   # conftest's design
    comparison = compare(read_plan(_plan(tmp_path)), result, "fake:abc")
    assert comparison.warnings == []
    assert [(r.level_n, r.agree) for r in comparison.rows] == [(0.5, False), (5.0, True)]
    assert (comparison.compared, comparison.agreed) == (2, 1)
    assert comparison.rows[1].measured is measured[5.0]
    assert "agree on 1 of 2 decisions" in comparison.agreement()
    data = summary(result, comparison)["plan"]
    json.dumps(data, allow_nan=False)
    assert (data["compared"], data["agree"], data["seeds"]) == (2, 1, 6)
    assert data["rows"][0]["predicted"]["error"] == 4.0
    assert data["rows"][0]["measured"]["error"] == measured[0.5].error
    assert summary(result)["plan"] is None


def test_the_html_has_the_table(result: StudyResult, tmp_path: Path) -> None:
    page = render_html(result, compare(read_plan(_plan(tmp_path)), result))
    section = page.split("<h2>Predicted (rig plan) beside measured</h2>", 1)[1].split("<h2>")[0]
    rows = re.findall(r"<tr><td class='l'>bolt</td>(.*?)</tr>", section)
    assert len(rows) == 2
    cells = [re.sub("<[^>]+>", "|", r).replace("||", "|").strip("|").split("|") for r in rows]
    assert cells[0][:3] == ["0.5", "4", "4"]   # Q0, beta, predicted eps
    assert cells[0][-3:] == ["DETECTED", "not detected", "NO"]
    assert cells[1][-3:] == ["DETECTED", "DETECTED", "yes"]
    assert "agree on 1 of 2 decisions" in section
    assert "Predicted (rig plan)" not in render_html(result)


def test_a_plan_of_part_of_the_levels_shows_dashes(result: StudyResult, tmp_path: Path) -> None:
    comparison = compare(read_plan(_plan(tmp_path, levels=(5.0,))), result)
    assert [(r.level_n, r.predicted is None, r.agree) for r in comparison.rows] == [
        (0.5, True, None), (5.0, False, True)]
    assert comparison.warnings == [f"{tmp_path / 'plan.json'}: no prediction for bolt at 0.5 N"]
    section = render_html(result, comparison).split("beside measured</h2>", 1)[1]
    first = re.search(r"<tr><td class='l'>bolt</td><td>0.5</td>(.*?)</tr>", section)
    assert first is not None and first.group(1).count(">-<") == 4   # eps, error, decision, agree


@pytest.mark.parametrize(("campaign", "match"), [
    ({"name": "other"}, "a plan of campaign 'other', the data in .* are of campaign 'fake'"),
    ({"reference": "bolt"}, "predicted against reference 'bolt', the analysis uses 'safe'"),
])
def test_a_plan_of_another_campaign_is_refused(result: StudyResult, tmp_path: Path,
                                               campaign: dict[str, str], match: str) -> None:
    with pytest.raises(PlanMismatch, match=match):
        compare(read_plan(_plan(tmp_path, **campaign)), result)


def test_a_changed_campaign_file_or_band_is_a_warning(result: StudyResult,
                                                     tmp_path: Path) -> None:
    path = _plan(tmp_path)
    doc = json.loads(path.read_text())
    doc["band_hz"] = [2.0, 6.0]
    path.write_text(json.dumps(doc))
    comparison = compare(read_plan(path), result, "fake:def")
    assert len(comparison.rows) == 2 and len(comparison.warnings) == 2
    assert "planned for campaign file 'fake:abc', the data were acquired with 'fake:def'" \
        in comparison.warnings[0]
    assert "predicted over 2-6 Hz at 0.9973 confidence, analysed over 1-7 Hz" \
        in comparison.warnings[1]


@pytest.mark.parametrize(("edit", "match"), [
    (lambda d: "{not json", r"plan.json: not JSON"),
    (lambda d: {**d, "plan_version": None}, r"plan_version: expected 1 .* got None"),
    (lambda d: [], r"plan_version: expected 1 .* got 'list'"),
    (lambda d: {**d, "campaign": {**d["campaign"], "name": 3}},
     r"campaign.name: expected str, got 3"),
    (lambda d: {**d, "seeds": "6"}, r"seeds: expected int, got '6'"),
    (lambda d: {**d, "band_hz": [1.0]}, r"band_hz: expected \[low, high\] in Hz, got \[1.0\]"),
    (lambda d: {**d, "detections": [{**d["detections"][0], "error": "big"}]},
     r"detections\[0\].error: expected .* got 'big'"),
    (lambda d: {**d, "detections": [{**d["detections"][0], "detected": 1}]},
     r"detections\[0\].detected: expected .* got 1"),
])
def test_a_garbled_plan_file_names_the_file_and_key(tmp_path: Path, edit: object,
                                                    match: str) -> None:
    path = _plan(tmp_path)
    new = edit(json.loads(path.read_text()))  # type: ignore[operator]
    path.write_text(new if isinstance(new, str) else json.dumps(new))
    with pytest.raises(PlanFileError, match=match):
        read_plan(path)
    with pytest.raises(PlanFileError, match=r"missing\.json: cannot read the plan file"):
        read_plan(tmp_path / "missing.json")


def test_the_error_figure_draws_the_predicted_eps(result: StudyResult, tmp_path: Path) -> None:
    from analysis.report_figures import error_figure

    predicted = list(read_plan(_plan(tmp_path)).detections)
    fig = error_figure(result, predicted)
    by_level = {t.name: t for t in fig.data if t.xaxis == "x"}
    by_beta = {t.name: t for t in fig.data if t.xaxis == "x2"}
    assert list(by_level["bolt (predicted)"].y) == [4.0, 9.0]
    assert list(by_level["bolt (predicted)"].x) == [0.5, 5.0]
    assert by_level["bolt (predicted)"].line.color == by_level["bolt"].line.color
    assert list(by_beta["bolt (predicted)"].x) == [4.0, 0.4]
    assert fig.layout.xaxis2.type == "log" and fig.layout.xaxis.type != "log"
    assert "bolt (predicted)" not in [t.name for t in error_figure(result).data]
