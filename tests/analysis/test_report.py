"""analysis.report and report_figures: the JSON summary against the result, the HTML is
self-contained and complete, the sigma band, a headless Chromium screenshot shows the figures."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from analysis.campaign_data import scan_campaign
from analysis.damage import LevelFrf
from analysis.report import render_html, summary, write_json
from analysis.report_figures import DAMAGED_COLOR, SAFE_COLOR, sigma_band_db
from analysis.study import StudyOptions, StudyResult, analyze


@pytest.fixture(scope="module")
def result(recorded: Path) -> StudyResult:
    return analyze(scan_campaign(recorded, workers=1))


@pytest.fixture(scope="module")
def page(result: StudyResult) -> str:
    return render_html(result)


def test_json_summary_has_the_documented_keys_and_values(result: StudyResult,
                                                         tmp_path: Path) -> None:
    write_json(result, tmp_path / "s.json")
    data = json.loads((tmp_path / "s.json").read_text())  # strict JSON: NaN would fail below
    assert "NaN" not in (tmp_path / "s.json").read_text()
    assert data["partial"] is False and data["problems"] == []
    assert [d["level_n"] for d in data["detections"]] == [0.5, 5.0]
    required = {"scenario", "level_n", "beta", "error", "threshold", "detected", "repetitions"}
    for found, d in zip(data["detections"], result.detections, strict=True):
        assert required <= set(found)
        assert found["error"] == d.error and found["detected"] == d.detected
    assert data["confusion"]["missed"] == 1
    level = result.levels["bolt"][5.0]
    frf = data["frfs"]["bolt"]["5"]
    assert set(frf) >= {"frequency", "magnitude", "phase", "coherence", "spread"}
    np.testing.assert_allclose(frf["frequency"], level.f_hz)
    np.testing.assert_allclose(np.array(frf["magnitude"]) * np.exp(1j * np.array(frf["phase"])),
                               level.mean, rtol=1e-12)
    np.testing.assert_allclose(frf["spread"], level.spread)
    assert frf["repetitions"] == 6 and frf["spread_kind"] == "magnitude"
    assert len(data["runs"]) == 24 and data["runs"][0]["used"] is True
    assert data["settings"]["resolution_hz"] == pytest.approx(0.25)
    assert data["settings"]["estimator"] == "H1" and data["software"]["analysis_rig"]


def test_nan_becomes_null(result: StudyResult) -> None:
    partial = analyze(scan_campaign(result.root, workers=1), StudyOptions(reference="x"))
    data = summary(partial)
    assert data["detections"] == [] and data["partial"] is True
    json.dumps(data, allow_nan=False)


def test_html_is_self_contained_and_has_every_section(page: str) -> None:
    sources = re.findall(r"(?:src|href)='([^']*)'", page)
    assert len(sources) == 6  # error, FRF x 2 scenarios, modes, coherence, control
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    for s in sources:
        assert base64.b64decode(s.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    for text in ("Complete result", "DETECTED", "not detected", "False-alarm tests",
                 "Against the known truth", "FRFs per scenario", "Modes per level", "Coherence",
                 "Control and data quality per run", "lateness p99", "lost frames",
                 "Software", "analysis_rig", "Configuration (reference run)", "reference: safe",
                 "bolt/L2-5N/rep06"):
        assert text in page, text


def test_html_of_a_partial_result_lists_the_problems(campaign_copy: Path, spoil: object) -> None:
    spoil(campaign_copy / "runs/bolt/L2-5N/rep02.h5", "garbage")  # type: ignore[operator]
    page = render_html(analyze(scan_campaign(campaign_copy, workers=1)))
    assert "PARTIAL result" in page and "23 of 24 runs used" in page
    assert "runs/bolt/L2-5N/rep02.h5 (run runs/bolt/L2-5N/rep02.h5): left out: unreadable" in page


@pytest.mark.parametrize("kind", ["magnitude", "db", "complex"])
def test_sigma_band_is_mean_plus_minus_sigma(kind: str) -> None:
    mean = np.array([1e-3, 2e-3j])
    spread = np.array([1e-4, 3.0]) if kind == "db" else np.array([1e-4, 5e-4])
    level = LevelFrf(f_hz=np.array([1.0, 2.0]), mean=mean, spread=spread, spread_kind=kind,
                     coherence=np.ones(2), run_ids=("a", "b"))
    lo, hi = sigma_band_db(level)
    if kind == "db":
        np.testing.assert_allclose(hi - lo, 2 * spread)
    else:
        np.testing.assert_allclose(10 ** (hi / 20), np.abs(mean) + spread)
        np.testing.assert_allclose(10 ** (lo / 20), np.abs(mean) - spread)


def _color_fraction(image: np.ndarray, color: str) -> float:
    rgb = np.array([int(color[i:i + 2], 16) for i in (1, 3, 5)]) / 255
    return float(np.mean(np.all(np.abs(image[..., :3] - rgb) < 0.08, axis=-1)))


def _screenshot(browser: str, html: Path) -> np.ndarray:
    from matplotlib.image import imread

    shot = html.with_suffix(".png")
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    "--window-size=1200,4000", f"--screenshot={shot}", html.as_uri()],
                   check=True, capture_output=True, timeout=120, cwd=html.parent)
    return imread(shot)


@pytest.mark.slow
def test_headless_chromium_shows_the_figures(page: str, tmp_path: Path) -> None:
    """As a person would: render the report, look for the curves' colours in the screenshot, and
    check that the same page without its images has none."""
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium not installed (apt-get install -y chromium; CI must install it)")
    (tmp_path / "report.html").write_text(page, encoding="utf-8")
    image = _screenshot(browser, tmp_path / "report.html")
    assert image.shape[:2] == (4000, 1200)
    assert _color_fraction(image, SAFE_COLOR) > 1e-3     # safe curves and sigma bands
    assert _color_fraction(image, DAMAGED_COLOR) > 1e-4  # damaged ones (text is black)
    (tmp_path / "bare.html").write_text(re.sub(r"<img [^>]*>", "", page), encoding="utf-8")
    assert _color_fraction(_screenshot(browser, tmp_path / "bare.html"), SAFE_COLOR) < 1e-5


def test_displayed_phases_agree_at_the_band_start_whatever_their_noisy_low_end() -> None:
    from analysis.report_figures import unwrapped_phase_deg

    f = np.linspace(0.0, 10.0, 201)
    h = np.exp(-1j * 2 * np.pi * 0.3 * f)          # a pure delay: phase -108 deg per Hz
    noisy = h.copy()
    noisy[:3] *= np.exp(1j * np.array([3.0, -3.0, 3.0]))   # a low end that unwraps differently
    a, b = unwrapped_phase_deg(f, h, 1.0), unwrapped_phase_deg(f, noisy, 1.0)
    assert -180 < a[20] <= 180 and np.allclose(a[20:], b[20:])
    assert np.allclose(np.diff(a[20:]), -108.0 * 0.05)
