"""Tests of `rig view`: the replay of run files into an .rrd with the live view's entities, values
equal to the run files', and bad input refused with exit code 2."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader
from typer.testing import CliRunner

from analysis.dataset import read_run
from rig.cli.app import app
from rig.live.blueprint import entity_path, level_color, reference_path
from rig.live.plot import QUANTITIES
from rig.loop.cycle import run_once
from rig.loop.limits import Limits
from rig.recorder import Recorder
from rig.stimulus.excitation import ChirpConfig, ControlConfig, Excitation
from rig.testing.fakes import LinearBackend
from sim.schema.runfile import RunMetadata

LIMITS = Limits(max_force_n=50.0, max_displacement_m=0.1, max_drive_v=5.0,
                max_drive_slew_v_per_s=1e4)
CHIRP = ChirpConfig(f_start_hz=0.5, f_stop_hz=10.0, duration_s=4.0, fade_in_s=0.5,
                    fade_out_s=0.2)
CONFIG = ("chirp:\n  f_start_hz: 0.5\n  f_stop_hz: 10.0\n  duration_s: 4.0\n  fade_in_s: 0.5\n"
          "  fade_out_s: 0.2\n")


def record(path: Path, run_id: str, level_index: int, level_n: float, *,
           compliance_m_per_n: float = 1e-4, config: str = CONFIG) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    run_once(LinearBackend(keep_drives=False, compliance_m_per_n=compliance_m_per_n),
             Excitation(CHIRP, ControlConfig(), level_n, 1e-3),
             Recorder(path, config_yaml=config, metadata=RunMetadata(
                 campaign="view", run_id=run_id, scenario=run_id.split("/")[0],
                 level_index=level_index, level_n=level_n,
                 repetition=int(run_id.rsplit("rep", 1)[1])).to_attrs()),
             limits=LIMITS, realtime=False, ramp_s=0.1)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("campaign")
    record(root / "runs/safe/L1-1N/rep01.h5", "safe/L1-1N/rep01", 1, 1.0)
    record(root / "runs/safe/L2-3N/rep01.h5", "safe/L2-3N/rep01", 2, 3.0)
    return root


def entity_rows(rrd: Path) -> Counter:
    rows: Counter = Counter()
    for chunk in RrdReader(rrd).stream():
        rows[chunk.entity_path.lstrip("/")] += chunk.num_rows
    return rows


def test_a_campaign_folder_replays_every_run_into_the_documented_entities(
        campaign: Path, tmp_path: Path) -> None:
    rrd = tmp_path / "replay.rrd"
    result = CliRunner().invoke(app, ["view", str(campaign), "--rrd", str(rrd), "--port",
                                      str(_free_port())])
    assert result.exit_code == 0, result.output
    assert "2 run(s)" in result.output
    rows = entity_rows(rrd)
    for run_id in ("safe/L1-1N/rep01", "safe/L2-3N/rep01"):
        n = len(read_run(campaign / "runs" / f"{run_id}.h5").samples)
        for key in ("drive", "force", "displacement", "chirp_freq"):
            assert rows[entity_path(key, run_id)] == n
        for key in ("events", "live_magnitude", "welch_magnitude", "welch_phase", "progress"):
            assert rows[entity_path(key, run_id)] >= 1, (key, run_id, dict(rows))


def test_a_replayed_run_has_the_file_s_values(campaign: Path, tmp_path: Path) -> None:
    path = campaign / "runs/safe/L2-3N/rep01.h5"
    rrd = tmp_path / "one.rrd"
    result = CliRunner().invoke(app, ["view", str(path), "--rrd", str(rrd), "--port",
                                      str(_free_port())])
    assert result.exit_code == 0, result.output
    batches = [c.to_record_batch() for c in RrdReader(rrd).stream()
               if c.entity_path == "/runs/safe/L2-3N/rep01/signals/force_n"]
    values = np.concatenate([b.column("Scalars:scalars").flatten().to_numpy() for b in batches])
    times = np.concatenate([b.column("time").cast("int64").to_numpy() for b in batches])
    run = read_run(path)
    order = np.argsort(times, kind="stable")
    np.testing.assert_array_equal(values[order], run.column("force_n"))
    texts = [t for c in RrdReader(rrd).stream() if c.entity_path.endswith("/events")
             for t in c.to_record_batch().column("TextLog:text").flatten().to_pylist()]
    assert any("level 2 (3 N): replay of" in t for t in texts)
    assert any(t.startswith("progress 100 %") for t in texts)  # the sweep from the config


def _free_port() -> int:
    from rig.live.hub import free_port

    return free_port()


@pytest.mark.parametrize(("args", "env", "match"), [
    (["view", "no/such/run.h5", "--rrd", "x.rrd"], {}, "expected a run file or a folder"),
    (["view", "{empty}", "--rrd", "x.rrd"], {}, "expected run files"),
    (["view", "{run}", "--rrd", "{run}"], {}, "--rrd: expected a new file"),
    (["view", "{run}"], {"DISPLAY": "", "WAYLAND_DISPLAY": ""}, "nothing to replay into"),
])
def test_bad_input_exits_2(campaign: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                           args: list[str], env: dict[str, str], match: str) -> None:
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    (tmp_path / "empty").mkdir()
    fill = {"{run}": str(campaign / "runs/safe/L1-1N/rep01.h5"), "{empty}": str(tmp_path / "empty")}
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, [fill.get(a, a) for a in args])
    assert result.exit_code == 2, result.output
    assert match in result.output


@pytest.fixture(scope="module")
def levels(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three levels x two repetitions of the reference scenario; the linear fake's compliance
    falls with the level (1e-4 m/N / Q0: -80, -86, -92 dB re 1 m/N), so each level's curve has
    its own height."""
    root = tmp_path_factory.mktemp("levels")
    config = CONFIG + "reference: safe\nrepetitions: 2\n"
    for index, level_n in enumerate((1.0, 2.0, 4.0), start=1):
        for rep in (1, 2):
            run_id = f"safe/L{index}-{level_n:g}N/rep{rep:02d}"
            record(root / "runs" / f"{run_id}.h5", run_id, index, level_n,
                   compliance_m_per_n=1e-4 / level_n, config=config)
    return root


def test_the_reference_s_mean_per_level_follows_its_last_repetition(levels: Path,
                                                                    tmp_path: Path) -> None:
    rrd = tmp_path / "levels.rrd"
    result = CliRunner().invoke(app, ["view", str(levels), "--rrd", str(rrd), "--port",
                                      str(_free_port())])
    assert result.exit_code == 0, result.output
    for index, level_n in enumerate((1.0, 2.0, 4.0), start=1):
        chunks = [c for c in RrdReader(rrd).stream()
                  if c.entity_path.lstrip("/") == reference_path(index)]
        assert chunks and all(c.is_static for c in chunks)
        rows = chunks[-1].to_record_batch().column("LineStrips2D:strips").to_pylist()
        y = np.array([p[1] for row in rows for strip in row for p in strip])
        np.testing.assert_allclose(-y / QUANTITIES["magnitude_db"].per_unit,
                                   20 * np.log10(1e-4 / level_n), atol=1e-3)


def screenshot(rrd: Path, png: Path) -> subprocess.CompletedProcess:
    """`rerun RRD --screenshot-to PNG` in a new viewer (1600 x 1000) on an Xvfb display."""
    from rig.live.hub import rerun_binary

    display = f":{100 + os.getpid() % 800}"
    xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", "1920x1200x24"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        return subprocess.run([rerun_binary(), str(rrd), "--screenshot-to", str(png),
                               "--window-size", "1600x1000", "--port", "auto"],  # a new viewer
                              capture_output=True, text=True, timeout=300,
                              env=dict(os.environ, DISPLAY=display, RERUN_ANALYTICS="false"))
    finally:
        xvfb.terminate()
        xvfb.wait()


def curve_columns(region: np.ndarray, color: tuple[int, int, int]) -> dict[int, np.ndarray]:
    """Column -> rows of the pixels of `region` (rows x columns x RGB, 0-255) within 40 of
    `color`."""
    near = np.linalg.norm(region[..., :3].astype(float) - color, axis=-1) < 40
    return {int(c): np.flatnonzero(near[:, c]) for c in np.flatnonzero(near.any(axis=0))}


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="no Xvfb (apt-get install xvfb "
                    "mesa-vulkan-drivers) to render a headless viewer")
def test_a_headless_viewer_shows_the_frfs_as_one_curve_per_level(levels: Path,
                                                                 tmp_path: Path) -> None:
    """The screenshot's FRF magnitude panels (live and Welch, the layout's lower row, left and
    right half of its upper part): each level's colour is a thin curve (a few pixels a column)
    across most of the panel's width, the levels at their own heights in order (-80, -86,
    -92 dB); the viewer logs no error."""
    from matplotlib.image import imread

    rrd, png = tmp_path / "shot.rrd", tmp_path / "shot.png"
    result = CliRunner().invoke(app, ["view", str(levels), "--rrd", str(rrd), "--port",
                                      str(_free_port())])
    assert result.exit_code == 0, result.output
    shot = screenshot(rrd, png)
    assert shot.returncode == 0, shot.stderr[-2000:]
    errors = [line for line in shot.stderr.splitlines()
              if "ERROR" in line or ("error" in line and "XDG_RUNTIME_DIR" not in line
                                     and "XSETTINGS" not in line)]
    assert errors == []
    image = np.round(imread(png) * 255).astype(np.uint8)
    height, width = image.shape[:2]
    panels = {"live": image[int(0.43 * height):int(0.68 * height), :width // 2],
              "welch": image[int(0.43 * height):int(0.68 * height), width // 2:]}
    for name, region in panels.items():
        middles = []
        for level in (1, 2, 3):
            columns = curve_columns(region, level_color(level))
            assert columns, f"{name}: no pixel of level {level}'s colour"
            xs = np.array(sorted(columns))
            curve = xs[xs < 0.8 * region.shape[1]]  # the plot, not its legend on the right
            assert curve.max() - curve.min() > 0.45 * region.shape[1], (name, level)
            thickness = np.median([len(columns[c]) for c in curve])
            assert thickness < 0.04 * region.shape[0], f"{name}: level {level} is a filled block"
            middles.append(np.median([np.median(columns[c]) for c in curve]))
        assert middles[0] < middles[1] < middles[2], (name, middles)  # -80 above -86 above -92
    print(f"screenshot: {png}")
