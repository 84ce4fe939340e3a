"""The live view's Welch FRF comes from the run file: a virtual-time simulated campaign streamed to
.rrd has each run's Welch FRF equal to `analysis.frf` on its file, also when the view missed rows;
the child drops its oldest blocks when it falls behind."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from analysis.dataset import read_run
from analysis.frf import frf_with_coherence
from rig.campaign import Selection, run_campaign
from rig.config import load_campaign
from rig.live.blueprint import entity_path
from rig.live.hub import HubOptions, LiveHub, free_port, live_factory
from rig.live.plot import PLOT_W, QUANTITIES
from rig.live.stream import Streamer, _Inbox
from rig.live.wire import RunLabel
from rig.loop.channels import CHANNELS, COLUMN
from rig.loop.cycle import run_once
from rig.loop.limits import Limits
from rig.recorder import Recorder
from rig.stimulus.excitation import ChirpConfig, ControlConfig, Excitation
from rig.testing.fakes import LinearBackend

RUN_ID = "safe/L1-5N/rep01"

def reference_frf(h5: Path):
    """`analysis.frf` on the file, as the docs say: the chirp's band, 0.05 Hz bins or coarser so
    that 7 segments fit (4 / duration)."""
    run = read_run(h5)
    fs = 1.0 / run.cycle_s
    freq = run.column("chirp_freq_hz")
    return frf_with_coherence(run.column("force_n"), run.column("displacement_m"), fs,
                              band_hz=(max(freq.min(), 0.0), min(freq.max(), fs / 2)),
                              resolution_hz=max(0.05, 4.0 * fs / len(freq)))


def welch_curves(rrd: Path, run_id: str) -> dict[str, tuple[bool, np.ndarray, np.ndarray]]:
    """key -> (static, frequencies Hz, values) of the Welch plots of `run_id`, back from the plot
    coordinates of their line strips (`rig.live.plot`, the default band 0-10 Hz)."""
    out = {}
    for chunk in RrdReader(rrd).stream():
        for key, quantity in (("welch_magnitude", "magnitude_db"), ("welch_phase", "phase_deg"),
                              ("welch_coherence", "coherence")):
            if chunk.entity_path.lstrip("/") == entity_path(key, run_id):
                rows = chunk.to_record_batch().column("LineStrips2D:strips").to_pylist()
                points = np.array([p for row in rows for strip in row for p in strip])
                out[key] = (chunk.is_static, points[:, 0] / PLOT_W * 10.0,
                            -points[:, 1] / QUANTITIES[quantity].per_unit)
    return out


def assert_welch_matches(rrd: Path, run_id: str, h5: Path) -> None:
    ref = reference_frf(h5)
    curves = welch_curves(rrd, run_id)
    assert sorted(curves) == ["welch_coherence", "welch_magnitude", "welch_phase"]
    for key, quantity, expected in (
            ("welch_magnitude", "magnitude_db", 20 * np.log10(np.abs(ref.h))),
            ("welch_phase", "phase_deg", np.degrees(np.angle(ref.h))),
            ("welch_coherence", "coherence", ref.coherence)):
        static, f_hz, values = curves[key]
        assert static
        # one strip: every bin, in plot coordinates (float32); magnitudes within the plot's range
        np.testing.assert_allclose(f_hz, ref.f_hz, rtol=0, atol=1e-4)
        np.testing.assert_allclose(values, np.clip(expected, *QUANTITIES[quantity].span),
                                   rtol=0, atol=1e-3)


@pytest.mark.slow
def test_a_virtual_time_simulated_campaign_has_its_welch_frf_in_the_rrd(tmp_path: Path,
                                                                        sim_campaign) -> None:
    path = sim_campaign("welch", seed=3, duration_s=40)
    campaign = load_campaign(path)
    rrd, out = tmp_path / "live.rrd", tmp_path / "out"
    with live_factory(HubOptions(rrd=rrd, port=free_port()), "welch",
                      campaign.spec.chirp.total_s) as sinks:
        (summary,) = run_campaign(campaign, out=out, selection=Selection(), resume=False,
                                  realtime=False, confirm=lambda _: True,
                                  report=lambda _: None, workers=1, sinks=sinks)
    assert summary.status == "complete"
    assert_welch_matches(rrd, RUN_ID, out / "runs" / f"{RUN_ID}.h5")


def test_the_welch_frf_comes_from_the_file_when_the_view_missed_rows(tmp_path: Path) -> None:
    h5 = tmp_path / "rep01.h5"
    _record(h5)
    run = read_run(h5)
    rows = run.samples[:, [run.columns.index(c.name) for c in CHANNELS]]
    rrd = tmp_path / "gap.rrd"
    with LiveHub(HubOptions(rrd=rrd, port=free_port())) as hub:
        target = hub.start("gap")
        assert target is not None
        view = Streamer(target, RunLabel("r", run_file=str(h5)))
        view.open(run.cycle_s, "gap")
        view.consume(rows[:2000])
        view.consume(rows[5000:])  # 3000 rows missed
        view.close("complete", "")
    assert view.missed == 3000
    assert_welch_matches(rrd, "r", h5)


def test_a_run_file_that_cannot_be_read_is_said_in_the_events(tmp_path: Path) -> None:
    rrd = tmp_path / "bad.rrd"
    with LiveHub(HubOptions(rrd=rrd, port=free_port())) as hub:
        target = hub.start("bad")
        assert target is not None
        view = Streamer(target, RunLabel("r", run_file=str(tmp_path / "none.h5")))
        view.open(1e-3, "bad")
        rows = np.zeros((100, len(CHANNELS)))
        rows[:, COLUMN["time_s"]] = np.arange(100) * 1e-3
        view.consume(rows)
        view.close("complete", "")
    log = [t for c in RrdReader(rrd).stream() if c.entity_path == "/runs/r/events"
           for t in c.to_record_batch().column("TextLog:text").flatten().to_pylist()]
    assert any(t.startswith("no Welch FRF for this run: ") and "none.h5" in t for t in log), log


def test_the_child_s_inbox_keeps_the_newest_blocks_when_it_falls_behind() -> None:
    inbox = _Inbox(max_rows=250)
    blocks = [np.full((100, len(CHANNELS)), float(i)) for i in range(5)]
    for b in blocks:
        inbox._put(b)
    taken = inbox.take()
    assert taken is not None
    # 500 rows came, at most 250 are kept: the newest whole blocks, 3 and 4
    np.testing.assert_array_equal(taken[:, 0], np.repeat([3.0, 4.0], 100))
    inbox._put(blocks[0])
    assert inbox.take() is blocks[0]  # one block: handed over as it is, no copy


def _record(path: Path) -> None:
    chirp = ChirpConfig(f_start_hz=0.5, f_stop_hz=10.0, duration_s=12.0, fade_in_s=0.5,
                        fade_out_s=0.2)
    run_once(LinearBackend(keep_drives=False), Excitation(chirp, ControlConfig(), 1.0, 1e-3),
             Recorder(path, config_yaml="", metadata={}),
             limits=Limits(max_force_n=50.0, max_displacement_m=0.1, max_drive_v=5.0,
                           max_drive_slew_v_per_s=1e4), realtime=False, ramp_s=0.1)
