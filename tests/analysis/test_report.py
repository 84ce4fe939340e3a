"""analysis.report and report_figures: the JSON summary against the result, the HTML is
self-contained and complete, the sigma band, a headless Chromium screenshot shows the figures."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from analysis.campaign_data import scan_campaign
from analysis.damage import LevelFrf
from analysis.report import relative_paths, render_html, summary, write_json
from analysis.report_figures import (
    DAMAGED_COLOR,
    SAFE_COLOR,
    band_range_db,
    error_figure,
    low_coherence_spans,
    sigma_band_db,
    unwrapped_phase_deg,
)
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
    library, rest = page.split("</script>", 1)
    assert re.search(r"plotly\.js v\d", library) and "Plotly.newPlot" in rest
    assert not re.findall(r"(?:src|href)\s*=", rest)  # nothing fetched (the screenshots run
    assert "<img" not in page and rest.count("<script") == 1 + 6  # offline), the cursors
    assert rest.count("rigCursors(document.getElementById(") == 6  # and a div per figure
    ids = re.findall(r"<div class='figure' id='([^']*)'>", page)
    assert ids == ["error", "frf-bolt", "frf-safe", "trend-1", "coherence", "control"]
    for text in ("Complete result", "DETECTED", "not detected", "False-alarm tests",
                 "Against the known truth", "FRFs per scenario", "Modal trends", "Coherence",
                 "Control and data quality per run", "lateness p99", "lost frames",
                 "Software", "analysis_rig", "Configuration (reference run", "reference: safe",
                 "bolt/L2-5N/rep06"):
        assert text in page, text
    assert "Resonances in" in page  # the modes figure (analysis.modes) opens the modal trends


def test_the_modal_trends_section_shows_the_figures_it_is_given(result: StudyResult) -> None:
    import plotly.graph_objects as go

    trend = go.Figure(go.Scatter(x=[1.0, 5.0], y=[3.1, 3.2], name="mode 1 frequency"))
    page = render_html(result, trends=[trend, trend])
    section = page.split("<h2>Modal trends</h2>", 1)[1].split("<h2>", 1)[0]
    assert section.count("class='figure'") == 1 + 2 and "mode 1 frequency" in section
    assert page.index("FRFs per scenario") < page.index("Modal trends") < page.index("Coherence")


def _headers(table_html: str) -> list[str]:
    return [re.sub(r"<[^>]+>", "", h) for h in re.findall(r"<th[^>]*>(.*?)</th>", table_html)]


def test_every_numeric_column_has_its_unit(page: str) -> None:
    unitless = {"scenario", "decision", "run", "file", "status", "used"}
    decisions = page.split("<h2>Decisions</h2>", 1)[1].split("Against the known truth", 1)[0]
    runs = page.split("<table>", -1)[-3]  # runs, settings, software
    headers = _headers(decisions) + _headers("<table>" + runs)
    assert "band error, Eq. 27 (m/N)" in headers and "beta = F / Q0 (1)" in headers
    assert len(headers) > 20
    for header in headers:
        assert header in unitless or re.search(r"\([^)]+\)$", header), header


def test_settings_show_the_friction_used_and_the_threshold_rounded(
        result: StudyResult, page: str, spec: SimpleNamespace) -> None:
    assert result.options.friction_force_n is None  # from the runs' metadata
    assert summary(result)["settings"]["friction_force_n"] == spec.friction_n
    settings = page.split("<h2>Settings</h2>", 1)[1].split("</table>", 1)[0]
    assert f"{spec.friction_n:g} N, from the run files" in settings
    assert "3.000 (two-sided" in settings and "2.99997" not in settings
    forced = analyze(scan_campaign(result.root, workers=1), StudyOptions(friction_force_n=4.0))
    assert "4 N, from --friction-force" in render_html(forced)
    assert summary(forced)["settings"]["friction_force_n"] == 4.0


def test_the_configuration_shows_paths_relative_to_the_campaign_folder(
        result: StudyResult, tmp_path: Path) -> None:
    root = tmp_path / "lab" / "out" / "demo"
    config = (f"rig:\n  plant: {tmp_path}/lab/configs/plant/pantograph.yaml\n  bus: null\n"
              "name: demo\n")
    page = render_html(replace(result, root=root, config_yaml=config))
    shown = page.split("<h2>Configuration", 1)[1]
    assert "plant: ../../configs/plant/pantograph.yaml" in shown and str(tmp_path) not in page
    assert "<h1>Damage detection: demo</h1>" in page
    assert "plant: '.../p.yaml'" in relative_paths("rig:\n  plant: /elsewhere/p.yaml\n",
                                                 Path("/home/x/out/demo"))
    assert relative_paths("not: [yaml", root) == "not: [yaml"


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
    return float(np.mean(_is(image, rgb)))


def _is(image: np.ndarray, rgb: np.ndarray, tolerance: float = 0.08) -> np.ndarray:
    return np.all(np.abs(image[..., :3] - rgb) < tolerance, axis=-1)


def _browser() -> str:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium not installed (apt-get install -y chromium; CI must install it)")
    return browser


def _screenshot(html: Path, size: tuple[int, int] = (1200, 4000)) -> np.ndarray:
    """Headless Chromium's screenshot of `html`, offline (every host name resolves to nothing)."""
    from matplotlib.image import imread

    shot = html.with_suffix(".png")
    subprocess.run([_browser(), "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    "--host-resolver-rules=MAP * ~NOTFOUND",
                    f"--window-size={size[0]},{size[1]}", f"--screenshot={shot}", html.as_uri()],
                   check=True, capture_output=True, timeout=300, cwd=html.parent)
    return imread(shot)


@pytest.mark.slow
def test_headless_chromium_shows_the_figures(page: str, tmp_path: Path) -> None:
    """As a person would: render the report, look for the curves' colours in the screenshot, and
    check that the same page without plotly.js has none (the figures are drawn by it)."""
    _browser()
    (tmp_path / "report.html").write_text(page, encoding="utf-8")
    image = _screenshot(tmp_path / "report.html")
    assert image.shape[:2] == (4000, 1200)
    assert _color_fraction(image, SAFE_COLOR) > 1e-3     # safe curves and sigma bands
    assert _color_fraction(image, DAMAGED_COLOR) > 1e-4  # damaged ones (text is black)
    library = page.split("</script>", 1)[0].rsplit("<script>", 1)[1]
    (tmp_path / "bare.html").write_text(page.replace(library, ""), encoding="utf-8")
    assert _color_fraction(_screenshot(tmp_path / "bare.html"), SAFE_COLOR) < 1e-5


def _as_at_1_n(level: LevelFrf, band_hz: tuple[float, float]) -> LevelFrf:
    """The level as the paper's 1 N runs look: -200 dB of noise with a random phase outside the
    band, coherence 0.5 at 1-2 Hz."""
    outside = (level.f_hz < band_hz[0]) | (level.f_hz > band_hz[1])
    rng = np.random.default_rng(1)
    mean = level.mean.copy()
    mean[outside] = 1e-10 * np.exp(2j * np.pi * rng.random(int(outside.sum())))
    coherence = level.coherence.copy()
    coherence[(level.f_hz >= 1.0) & (level.f_hz <= 2.0)] = 0.5
    coherence[(level.f_hz > 2.0)] = 1.0
    return replace(level, mean=mean, spread=np.where(outside, 1e-11, level.spread),
                   coherence=coherence)


def _only(page: str, anchor: str) -> str:
    """The report with everything but one figure hidden (as an engineer zoomed on it)."""
    css = ("<style>body>:is(h1,h2,h3,p,ul,table,pre),.figure:not(#" + anchor
           + "){display:none}</style>")  # plotly measures text in an svg of its own in body
    return page.replace("</head>", css + "</head>", 1)


def _plot_area(panel: np.ndarray) -> tuple[slice, slice]:
    """The rows of a panel's plot area (the first block of rows of its grey out-of-band area on
    the right) and the middle 60 % of the columns between the grey areas on its left and right
    (inside the band)."""
    grey = _is(panel, np.full(3, 240 / 255), 0.02)
    columns = np.flatnonzero(grey.mean(axis=0) > 0.3)
    widest = int(np.argmax(np.diff(columns)))
    start, stop = columns[widest], columns[widest + 1]
    rows = np.flatnonzero(grey[:, columns[widest + 1:]].mean(axis=1) > 0.5)
    gaps = np.flatnonzero(np.diff(rows) > 10)  # between rows of panels (a grid line is thinner)
    last = rows[gaps[0]] if gaps.size else rows[-1]
    return (slice(rows[0], last + 1),
            slice(start + (stop - start) // 5, stop - (stop - start) // 5))


def _rows_spanned(mask: np.ndarray) -> float:
    """Fraction of the image's rows that hold a pixel of `mask`, from the first to the last."""
    rows = np.flatnonzero(mask.any(axis=1))
    return 0.0 if rows.size == 0 else (rows[-1] - rows[0] + 1) / mask.shape[0]


@pytest.mark.slow
def test_a_screenshot_of_an_frf_at_1_n_shows_curves_an_engineer_can_read(
        result: StudyResult, tmp_path: Path) -> None:
    """At 1 N in the paper: noise far below the in-band curve outside the band and low coherence
    at 1-2 Hz. In the screenshot of the FRF figure, the in-band part of the magnitude and phase
    curves fills most of each panel's height (neither is squashed by the noise, the phase not
    unwrapped across it), and the low-coherence bins are shaded."""
    _browser()
    band = result.band_hz
    levels = {s: {q: _as_at_1_n(lv, band) for q, lv in by.items()}
              for s, by in result.levels.items()}
    page = render_html(replace(result, channel_levels={result.primary: levels}))
    (tmp_path / "frf.html").write_text(_only(page, "frf-bolt"), encoding="utf-8")
    image = _screenshot(tmp_path / "frf.html", (1200, 800))
    height, width = image.shape[:2]
    red = _is(image, np.array([int(DAMAGED_COLOR[i:i + 2], 16) for i in (1, 3, 5)]) / 255)
    top_row = slice(0, height // 2)  # 0.5 N: the first of two rows of (magnitude, phase) panels
    for half in (slice(0, width // 2), slice(width // 2, width)):
        rows, inner = _plot_area(image[top_row, half])
        assert inner.stop - inner.start > 0.15 * width / 2 and rows.stop - rows.start > 150
        assert _rows_spanned(red[top_row, half][rows, inner]) > 0.5, half
    shading = np.array([255, 230, 199]) / 255  # LOW_COHERENCE_FILL on white
    assert np.mean(_is(image[top_row, : width // 2], shading, 0.03)) > 0.005
    assert np.mean(_is(image[height // 2:, : width // 2], shading, 0.03)) > 0.005


def test_the_magnitude_range_is_set_by_the_band() -> None:
    f = np.linspace(0.0, 10.0, 201)
    h = 1e-3 / (1 + 1j * f)
    h[(f < 1) | (f > 7)] = 1e-10  # -200 dB outside the band
    level = LevelFrf(f_hz=f, mean=h, spread=0.05 * np.abs(h), spread_kind="magnitude",
                     coherence=np.ones_like(f), run_ids=("a", "b"))
    low, high = band_range_db([level], (1.0, 7.0))
    inside = 20 * np.log10(np.abs(h[(f >= 1) & (f <= 7)]))
    assert inside.min() - 3 < low < inside.min() and inside.max() < high < inside.max() + 3


def test_low_coherence_spans_cover_the_bins_below_the_limit() -> None:
    f = np.arange(10) * 0.5
    coherence = np.array([0.9, 0.5, 0.5, 0.9, 0.9, 0.1, 0.9, 0.9, 0.9, 0.2])
    assert low_coherence_spans(f, coherence, 0.8) == [(0.25, 1.25), (2.25, 2.75), (4.25, 4.75)]
    assert low_coherence_spans(f, np.ones(10), 0.8) == []


def test_the_phase_is_unwrapped_within_the_band_only() -> None:
    f = np.linspace(0.0, 10.0, 201)
    h = np.exp(-1j * 2 * np.pi * 0.3 * f)          # a pure delay: phase -108 deg per Hz
    noisy = h.copy()
    outside = (f < 1.0) | (f > 7.0)
    noisy[outside] *= np.exp(1j * np.random.default_rng(0).uniform(-3, 3, int(outside.sum())))
    a, b = unwrapped_phase_deg(f, h, (1.0, 7.0)), unwrapped_phase_deg(f, noisy, (1.0, 7.0))
    assert np.isnan(a[outside]).all() and np.isnan(b[outside]).all()
    assert -180 < a[20] <= 180 and np.allclose(a[~outside], b[~outside])
    assert np.allclose(np.diff(a[~outside]), -108.0 * 0.05)
    assert a[~outside].max() - a[~outside].min() == pytest.approx(108.0 * 6)


def test_the_error_figure_labels_the_threshold_and_ticks_the_betas(result: StudyResult) -> None:
    fig = error_figure(result)
    labels = [a.text for a in fig.layout.annotations]
    assert labels.count("threshold z = 3.00 (99.73 % confidence)") == 2
    assert fig.layout.xaxis2.type == "log" and list(fig.layout.xaxis2.tickvals) == [0.4, 4.0]
    assert list(fig.layout.xaxis2.ticktext) == ["0.4", "4"]
    lines = [s for s in fig.layout.shapes if s.type == "line"]
    assert [s.y0 for s in lines] == [result.threshold] * 2


def _dom_after(page: str, script: str, tmp_path: Path) -> str:
    """Headless Chromium's DOM of `page` (offline) after `script` ran on load."""
    html_file = tmp_path / "cursors.html"
    html_file.write_text(page.replace("</body>", f"<script>{script}</script></body>", 1),
                         encoding="utf-8")
    done = subprocess.run([_browser(), "--headless", "--no-sandbox", "--disable-gpu",
                           "--host-resolver-rules=MAP * ~NOTFOUND", "--virtual-time-budget=20000",
                           "--dump-dom", html_file.as_uri()],
                          check=True, capture_output=True, text=True, timeout=300)
    return done.stdout


@pytest.mark.slow
def test_placed_cursors_read_two_points_and_their_difference(page: str, tmp_path: Path) -> None:
    """Two cursors placed on a scenario's FRF (as two clicks would) draw two dashed lines over the
    figure's own shading and read x, y and B - A in the axes' units; a third moves A; a
    double-click clears them and leaves the shading. One page: the figure's rendered text and
    shape count are kept after each step (`<pre id="after-N">`)."""
    steps = ["gd.rigPlace(2.5, -80, L.xaxis, L.yaxis, 'mean');"
             "gd.rigPlace(3.25, -86.5, L.xaxis, L.yaxis, 'mean');",
             "gd.rigPlace(4.0, -90, L.xaxis, L.yaxis, '');",
             "gd.emit('plotly_doubleclick');"]
    script = ("var gd = document.querySelector('#frf-safe .plotly-graph-div');"
              "var L = gd._fullLayout, own = (L.shapes || []).length;"
              "function keep(n) { var e = document.createElement('pre'); e.id = 'after-' + n;"
              " e.textContent = 'shapes ' + own + ' ' + gd._fullLayout.shapes.length + ' | '"
              " + gd.textContent; document.body.appendChild(e); }"
              + "".join(f"setTimeout(function () {{ {step} setTimeout(function () {{ keep({i}); }},"
                        f" 500); }}, {1000 * (i + 1)});" for i, step in enumerate(steps)))
    dom = _dom_after(page, script, tmp_path)
    placed, moved, cleared = (dom.split(f'<pre id="after-{i}">', 1)[1].split("</pre>", 1)[0]
                              for i in range(3))
    assert "A: 2.5000 Hz, -80.000 dB re 1 m/N (mean)" in placed
    assert "B: 3.2500 Hz, -86.500 dB re 1 m/N (mean)" in placed
    assert "B - A: 0.7500 Hz, -6.500 dB re 1 m/N" in placed
    own, now = map(int, placed.split("shapes ", 1)[1].split(" | ", 1)[0].split())
    assert own > 0 and now == own + 2  # the coherence shading kept, two cursor lines added
    assert "A: 4.0000 Hz, -90.000 dB re 1 m/N" in moved and "B: 3.2500 Hz" in moved
    assert "B - A: 0.7500" not in cleared and cleared.startswith(f"shapes {own} {own} |")
