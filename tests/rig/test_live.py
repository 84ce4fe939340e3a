"""Tests of the live view: the live FRF against closed forms, and a recording saved to .rrd during
a run, read back with rerun's own reader and compared with the run's HDF5 file."""

from __future__ import annotations

import json
import math
import pickle
import socket
import threading
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from analysis.dataset import read_run
from rig.live import stream as live_stream
from rig.live import wire
from rig.live.blueprint import ENTITIES, blueprint, entity_path
from rig.live.frf import LiveFrf, LiveFrfError
from rig.live.hub import HubError, HubOptions, LiveHub, add_rrd_footer, free_port
from rig.live.stream import Streamer
from rig.live.view import LiveView, LiveViewFactory
from rig.live.wire import LiveTarget, RunLabel
from rig.loop.channels import CHANNELS, COLUMN
from rig.loop.cycle import run_once
from rig.loop.limits import Limits
from rig.manifest import PlannedRun
from rig.recorder import Recorder
from rig.stimulus.excitation import ChirpConfig, ControlConfig, Excitation
from rig.testing.fakes import LinearBackend
from rig.testing.rrd import curve, read_rrd, scalars, texts

pytestmark = pytest.mark.xdist_group("live-rrd")  # one worker records the module's run, once

LIMITS = Limits(max_force_n=50.0, max_displacement_m=0.1, max_drive_v=5.0,
                max_drive_slew_v_per_s=1e4)
COMPLIANCE = 1e-4  # m/N of the linear fake: its transmissibility, exactly


def chirp_signals(duration_s: float = 100.0, rate: float = 0.1, dt: float = 1e-3,
                  delay_s: float = 0.013, gain: float = 3e-4, offset: float = 0.3):
    """q = 2 sin(phi(t)) + offset, x = gain * 2 sin(phi(t - delay)): H(f) = gain e^(-2j pi f d)
    up to the chirp's slow change of frequency over the delay."""
    t = np.arange(0.0, duration_s, dt)
    phase = np.pi * rate * t ** 2
    q = 2.0 * np.sin(phase) + offset
    x = gain * 2.0 * np.sin(np.pi * rate * (t - delay_s) ** 2)
    return phase, rate * t, q, x


def feed(frf: LiveFrf, block: int, *arrays: np.ndarray) -> None:
    for i in range(0, len(arrays[0]), block):
        frf.add(*(a[i:i + block] for a in arrays))


def test_live_frf_of_a_gain_and_delay_matches_the_closed_form() -> None:
    phase, freq, q, x = chirp_signals()
    frf = LiveFrf(cycle_s=1e-3, step_hz=0.05, periods=2)
    feed(frf, 100, phase, freq, q, x)
    f, h = frf.f_hz, frf.h
    sel = f > 0.5
    assert np.count_nonzero(sel) > 150
    np.testing.assert_allclose(np.abs(h[sel]), 3e-4, rtol=3e-3)  # the offset is rejected
    np.testing.assert_allclose(np.angle(h[sel]), -2 * np.pi * f[sel] * 0.013, atol=3e-3)
    bins = np.floor(f / 0.05 + 1e-9)
    assert np.all(np.diff(bins) == 1)  # one point per 0.05 Hz bin, in sweep order


def test_live_frf_does_not_depend_on_the_block_size_and_keeps_a_bounded_history() -> None:
    arrays = chirp_signals(duration_s=40.0)
    small, large = (LiveFrf(cycle_s=1e-3, history_s=5.0) for _ in range(2))
    feed(small, 37, *arrays)
    feed(large, 4096, *arrays)
    np.testing.assert_allclose(small.f_hz, large.f_hz, rtol=0, atol=1e-12)
    np.testing.assert_allclose(small.h, large.h, rtol=1e-9)
    assert len(small._hist) <= 5000 and len(large._hist) <= 5000


def test_live_frf_leaves_out_rows_whose_phase_does_not_advance() -> None:
    phase, freq, q, x = chirp_signals(duration_s=30.0)
    ref = LiveFrf(cycle_s=1e-3)
    feed(ref, 500, phase, freq, q, x)
    held = LiveFrf(cycle_s=1e-3)  # the loop's first rows and ramp-down repeat the phase
    rep = np.r_[0, 0, np.arange(len(phase)), [len(phase) - 1] * 50]
    feed(held, 500, phase[rep], freq[rep], q[rep], x[rep])
    np.testing.assert_allclose(held.h, ref.h, rtol=1e-12)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"cycle_s": 0.0}, r"cycle_s: expected a finite value > 0, got 0.0"),
    ({"cycle_s": 1e-3, "step_hz": math.nan}, r"step_hz: expected a finite value > 0, got nan"),
    ({"cycle_s": 1e-3, "history_s": -1.0}, r"history_s: expected a finite value > 0, got -1.0"),
    ({"cycle_s": 1e-3, "periods": 0}, r"periods: expected an integer >= 1, got 0"),
    ({"cycle_s": 1e-3, "periods": 1.5}, r"periods: expected an integer >= 1, got 1.5"),
])
def test_live_frf_bad_parameters(kwargs: dict, match: str) -> None:
    with pytest.raises(LiveFrfError, match=match):
        LiveFrf(**kwargs)


# -- a recording of a run, read back ----------------------------------------------------------

@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, LiveView]:
    """A 6 s chirp on the linear fake, recorded to HDF5 and saved to .rrd through the hub."""
    tmp = tmp_path_factory.mktemp("live")
    chirp = ChirpConfig(f_start_hz=0.5, f_stop_hz=10.0, duration_s=6.0, fade_in_s=0.5,
                        fade_out_s=0.2)
    stimulus = Excitation(chirp, ControlConfig(), 1.0, 1e-3)
    h5, rrd = tmp / "rep01.h5", tmp / "run.rrd"
    with LiveHub(HubOptions(rrd=rrd, port=free_port())) as hub:
        target = hub.start("test-campaign")
        assert target is not None
        view = LiveView(target, RunLabel("safe/L1-1N/rep01", 1, 1.0, chirp.total_s, str(h5)))
        result = run_once(LinearBackend(keep_drives=False), stimulus,
                          Recorder(h5, config_yaml="", metadata={}), limits=LIMITS,
                          realtime=False, ramp_s=0.1, sinks=[view])
    assert result.status == "complete"
    return h5, rrd, view


def test_the_rrd_holds_every_documented_entity_of_the_run(recorded) -> None:
    _, rrd, view = recorded
    found = read_rrd(rrd)
    n = len(read_run(recorded[0]).samples)
    assert (view.missed, view.rows, view.streamed, view.muted) == (0, n, n, False)
    missing = [k for k in ENTITIES if entity_path(k, "safe/L1-1N/rep01") not in found]
    assert missing == []
    assert RrdReader(rrd).blueprints(), "the layout is sent with the recording"
    assert [r.recording_id for r in RrdReader(rrd).recordings()] == ["test-campaign"]


def test_the_rrd_signals_match_the_hdf5_file_sample_for_sample(recorded) -> None:
    h5, rrd, _ = recorded
    run = read_run(h5)
    found = read_rrd(rrd)
    run_id = "safe/L1-1N/rep01"
    expected_ns = np.round(run.column("time_s") * 1e9).astype(np.int64)
    for key, column, unit in (("drive", "drive_v", 1.0), ("force", "force_n", 1.0),
                              ("displacement", "displacement_m", 1e3),  # mm
                              ("chirp_freq", "chirp_freq_hz", 1.0)):
        times, values = scalars(found[entity_path(key, run_id)])
        assert len(values) == len(run.samples) == run.stop["rows"]
        np.testing.assert_array_equal(times, expected_ns)
        np.testing.assert_array_equal(values, run.column(column) * unit)
    for key, column in (("amplitude", "force_amplitude_n"), ("target", "target_force_n")):
        times, values = scalars(found[entity_path(key, run_id)])
        positive = run.column(column) > 0
        np.testing.assert_array_equal(times, expected_ns[positive])
        np.testing.assert_allclose(values, 20 * np.log10(run.column(column)[positive]),
                                   rtol=0, atol=1e-12)


def test_the_rrd_events_and_frfs(recorded) -> None:
    _, rrd, _ = recorded
    found = read_rrd(rrd)
    run_id = "safe/L1-1N/rep01"
    log = texts(found[entity_path("events", run_id)])
    assert log[0].startswith("run safe/L1-1N/rep01 started, level 1 (1 N): fake backend")
    assert log[-1].startswith("run safe/L1-1N/rep01 ended: complete (")
    assert any(t.startswith("progress 100 %") for t in log)
    # the linear fake's transmissibility is COMPLIANCE exactly: -80 dB, 0 deg, over the band
    live = found[entity_path('live_magnitude', run_id)]
    assert not any(static for static, _ in live), "the live FRF grows on the run's timeline"
    f_hz, db = curve(live, "magnitude_db")
    np.testing.assert_allclose(db, 20 * math.log10(COMPLIANCE), atol=1e-4)  # float32 points
    assert f_hz.min() < 2.5 and f_hz.max() > 9.0 and np.all(np.diff(f_hz) >= 0)
    _, deg = curve(found[entity_path('live_phase', run_id)], "phase_deg")
    np.testing.assert_allclose(deg, 0.0, atol=1e-4)
    welch = found[entity_path('welch_magnitude', run_id)]
    assert all(static for static, _ in welch), "the Welch FRF is static: it stays in the overlay"
    np.testing.assert_allclose(curve(welch, "magnitude_db")[1], 20 * math.log10(COMPLIANCE),
                               atol=1e-4)
    for key in ("live_magnitude", "welch_coherence"):  # every plot has its axes and legend
        assert f"{entity_path(key, run_id)}/axes/grid" in found
        (legend_text,) = texts_of(found[f"{entity_path(key, run_id)}/legend"], "Points2D")
        assert legend_text == "L1 1 N"


def texts_of(batches: list, archetype: str) -> list[str]:
    return [t for _, b in batches for t in b.column(f"{archetype}:labels").flatten().to_pylist()]


def test_the_layout_names_the_run_and_shows_its_scenario_s_frfs_over_the_whole_timeline() -> None:
    bp = blueprint("cracked/L2-5N/rep03")
    views = {}

    def walk(item) -> None:
        for child in getattr(item, "contents", None) or []:
            walk(child)
        if hasattr(item, "class_identifier"):
            views[item.name] = item

    walk(bp.root_container)
    names = " | ".join(str(n) for n in views)
    assert "Drive (V) · cracked/L2-5N/rep03" in names and "Displacement (mm)" in names
    frf = [v for n, v in views.items() if "FRF" in str(n) or "coherence" in str(n)]
    assert len(frf) == 4 and all(v.class_identifier == "2D" for v in frf)
    assert all(str(v.name).endswith(" · cracked") for v in frf)


def test_a_hub_that_is_gone_mutes_the_view_instead_of_buffering() -> None:
    target = LiveTarget(f"rerun+http://127.0.0.1:{free_port()}/proxy", "nobody-listens")
    view = Streamer(target, RunLabel("safe/L1-1N/rep01"))
    view.open(1e-3, "no hub")
    assert view.muted
    rows = np.zeros((100, len(CHANNELS)))
    rows[:, COLUMN["time_s"]] = np.arange(100) * 1e-3
    view.consume(rows)
    view.close("complete", "")
    assert view.rows == 0


def test_rows_the_lossy_reader_missed_are_counted_and_said(tmp_path: Path) -> None:
    rrd = tmp_path / "gap.rrd"
    with LiveHub(HubOptions(rrd=rrd, port=free_port())) as hub:
        target = hub.start("gap")
        assert target is not None
        view = Streamer(target, RunLabel("r"))
        view.open(1e-3, "gap")
        rows = np.zeros((300, len(CHANNELS)))
        rows[:, COLUMN["time_s"]] = np.arange(300) * 1e-3
        rows[:, COLUMN["ok"]] = 1.0
        rows[150:152, COLUMN["ok"]] = 0.0
        view.consume(rows[:100])
        view.consume(rows[140:])  # 40 rows overtaken
        view.close("complete", "")
    assert (view.missed, view.rows, view.bad_cycles) == (40, 260, 2)
    log = texts(read_rrd(rrd)["runs/r/events"])
    assert any("missed 40 rows before t = 0.140 s" in t for t in log)
    assert any(t.startswith("fault: 2 cycle(s) with stale inputs") for t in log)
    assert log[-2] == "no Welch FRF here: no run file given"
    assert entity_path("welch_magnitude", "r") not in read_rrd(rrd)


def test_the_factory_pickles_and_labels_each_run() -> None:
    factory = LiveViewFactory(LiveTarget("rerun+http://127.0.0.1:1/proxy", "c"), sweep_s=202.0)
    (view,) = pickle.loads(pickle.dumps(factory))(PlannedRun("bolt", 3, 5.0, 7), Path("r.h5"))
    assert (view.label, view.lossless, view.path) == (
        RunLabel("bolt/L3-5N/rep07", 3, 5.0, 202.0, "r.h5"), False, "runs/bolt/L3-5N/rep07")


def test_the_factory_reads_the_band_reference_and_repetitions_from_campaign_yaml(
        tmp_path: Path) -> None:
    (tmp_path / "campaign.yaml").write_text(
        "chirp: {f_start_hz: 1.0, f_stop_hz: 20.0}\nreference: safe\nrepetitions: 3\n")
    factory = LiveViewFactory(LiveTarget("rerun+http://127.0.0.1:1/proxy", "c"), sweep_s=202.0)
    run_file = tmp_path / "runs/bolt/L3-5N/rep03.h5"
    (view,) = factory(PlannedRun("bolt", 3, 5.0, 3), run_file)
    assert view.label == RunLabel("bolt/L3-5N/rep03", 3, 5.0, 202.0, str(run_file),
                                  band_hz=(1.0, 20.0), reference="safe", repetitions=3)
    assert (view.label.scenario, view.label.repetition) == ("bolt", 3)


@pytest.mark.parametrize(("options", "match"), [
    (HubOptions(port=0, rrd=Path("x.rrd")), r"port: expected 1..65535, got 0"),
    (HubOptions(rrd=Path(__file__)), r"--rrd: expected a new file, got existing"),
])
def test_hub_bad_options(options: HubOptions, match: str) -> None:
    with pytest.raises(HubError, match=match):
        LiveHub(options)


def test_a_hub_asking_for_nothing_gives_no_target() -> None:
    with LiveHub(HubOptions()) as hub:
        assert hub.start("x") is None


def test_the_child_closes_its_run_when_the_acquisition_goes_away(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A reset connection mid-run (the acquisition died) still closes the stream (incomplete) and
    the child's thread returns, instead of waiting forever."""
    real_read, calls = live_stream.read_frame, []

    def read_then_reset(sock: socket.socket):
        calls.append(1)
        if len(calls) > 2:  # the open frame and one row frame, then the peer is gone
            raise ConnectionResetError("reset by peer")
        return real_read(sock)

    monkeypatch.setattr(live_stream, "read_frame", read_then_reset)
    ours, theirs = socket.socketpair()
    child = threading.Thread(target=live_stream.serve, args=(theirs,), daemon=True)
    child.start()  # (os.nice in serve: this thread only)
    target = LiveTarget(f"rerun+http://127.0.0.1:{free_port()}/proxy", "nobody")
    wire.write_frame(ours, b"o", wire.open_message(target, RunLabel("r"), 1e-3, ""))
    assert ours.recv(1) == b"k"
    rows = np.zeros((10, len(CHANNELS)))
    rows[:, COLUMN["time_s"]] = np.arange(10) * 1e-3
    wire.write_frame(ours, b"r", rows)
    child.join(10.0)
    assert not child.is_alive()
    assert json.loads(ours.recv(4096)) == {"rows": 0, "missed": 0}  # muted: no hub


def test_db_of_zero_is_nan_without_a_warning() -> None:
    """A live-FRF bin still at exactly 0 (displacement below one count) is no bar, not -inf."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        db = live_stream._db(np.array([0.0, 1.0, -10.0, 1e-3 + 0j]))
    assert np.isnan(db[0])
    np.testing.assert_allclose(db[1:], [0.0, 20.0, -60.0], atol=1e-12)


def test_a_file_that_cannot_get_a_footer_is_left_as_it_was_and_said(tmp_path: Path) -> None:
    # the success path: every .rrd file the hub writes in these tests is read with rerun's
    # "no footer" warning as an error (pyproject.toml)
    path = tmp_path / "campaign.rrd"
    path.write_bytes(b"not an rrd file" * 100)
    problem = add_rrd_footer(path)
    assert problem.startswith(f"{path}: left without a footer (rerun rrd migrate: ")
    assert path.read_bytes() == b"not an rrd file" * 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["campaign.rrd"]  # no temporary left
