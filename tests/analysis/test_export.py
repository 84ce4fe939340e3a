"""analysis.export: the FRFs and decisions as .mat (read back with scipy.io.loadmat) and CSV
(read back with the csv module)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from scipy.io import loadmat

from analysis.campaign_data import scan_campaign
from analysis.export import DETECTION_COLUMNS, FRF_COLUMNS, ExportError, write_csv, write_mat
from analysis.study import analyze


@pytest.fixture(scope="module")
def result(recorded: Path):
    return analyze(scan_campaign(recorded, workers=1))


def _levels(result):
    return [(s, q, lv) for s, by_level in result.levels.items() for q, lv in by_level.items()]


def test_the_mat_file_reads_back_with_scipy(result, tmp_path: Path) -> None:
    path = tmp_path / "frfs.mat"
    write_mat(path, result)
    mat = loadmat(path, squeeze_me=True, simplify_cells=True)
    frfs, levels = mat["frfs"], _levels(result)
    assert len(frfs) == len(levels)
    for got, (scenario, level_n, lv) in zip(frfs, levels, strict=True):
        assert (got["scenario"], got["level_n"], got["repetitions"]) == (scenario, level_n,
                                                                          lv.n_used)
        np.testing.assert_array_equal(got["f_hz"], lv.f_hz)
        assert (got["response"], got["frf_unit"]) == ("displacement", "m/N")
        np.testing.assert_array_equal(got["h"], lv.mean)
        np.testing.assert_array_equal(got["coherence"], lv.coherence)
    detections = mat["detections"]
    detections = [detections] if isinstance(detections, dict) else list(detections)
    assert [(d["scenario"], d["level_n"], bool(d["detected"])) for d in detections] == [
        (d.scenario, d.level_n, d.detected) for d in result.detections]
    np.testing.assert_allclose([d["error"] for d in detections],
                               [d.error for d in result.detections])
    assert mat["reference"] == result.reference
    np.testing.assert_array_equal(mat["band_hz"], result.band_hz)


def test_the_csv_files_hold_every_bin_and_decision(result, tmp_path: Path) -> None:
    frfs, detections = write_csv(tmp_path / "csv", result)
    with frfs.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == FRF_COLUMNS
    levels = _levels(result)
    assert len(rows) == sum(len(lv.f_hz) for _, _, lv in levels)
    scenario, level_n, lv = levels[-1]
    last = [r for r in rows if r["scenario"] == scenario and float(r["level_n"]) == level_n]
    assert {(r["response"], r["frf_unit"]) for r in rows} == {("displacement", "m/N")}
    h = np.array([float(r["h_real"]) + 1j * float(r["h_imag"]) for r in last])
    np.testing.assert_array_equal(h, lv.mean)  # written to the last digit
    np.testing.assert_allclose([float(r["magnitude_db"]) for r in last],
                               20 * np.log10(np.abs(lv.mean)))
    with detections.open(newline="") as f:
        decisions = list(csv.DictReader(f))
    assert tuple(decisions[0]) == DETECTION_COLUMNS
    assert [(d["scenario"], float(d["level_n"]), d["detected"]) for d in decisions] == [
        (d.scenario, d.level_n, str(d.detected)) for d in result.detections]


def test_existing_files_are_never_overwritten(result, tmp_path: Path) -> None:
    (tmp_path / "x.mat").write_text("keep")
    with pytest.raises(ExportError, match=r"x\.mat: expected a new file, got an existing one"):
        write_mat(tmp_path / "x.mat", result)
    (tmp_path / "detections.csv").write_text("keep")
    with pytest.raises(ExportError, match=r"detections\.csv: expected a new file"):
        write_csv(tmp_path, result)
    assert not (tmp_path / "frfs.csv").exists()
    assert (tmp_path / "x.mat").read_text() == (tmp_path / "detections.csv").read_text() == "keep"
