"""The live view of a run with response channels (issue 15): each response streamed sample for
sample, its Welch FRF against the force and its coherence drawn at the run's end, a tab of each in
the layout; a replay of the run file streams the same. Read back with rerun's own reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analysis.dataset import read_run
from analysis.frf import frf_with_coherence
from rig.backends.sim import SimBackend
from rig.live.blueprint import blueprint, response_frf_path, response_path
from rig.live.hub import HubOptions, LiveHub, free_port
from rig.live.plot import QUANTITIES
from rig.live.replay import replay
from rig.live.stream import welch_frf
from rig.live.view import LiveView
from rig.live.wire import LiveResponse, RunLabel, live_responses
from rig.loop.cycle import RING_S, run_once
from rig.loop.limits import Limits
from rig.recorder import Recorder
from rig.stimulus.excitation import ChirpConfig, ControlConfig, Excitation
from rig.testing.rrd import curve, read_rrd, scalars
from sim.plant_config import load_plant
from sim.schema.channels import Channel

pytestmark = pytest.mark.xdist_group("live-responses")  # one worker records the module's run, once

ROOT = Path(__file__).resolve().parents[2]
RUN_ID = "safe/L1-5N/rep01"
BAND_HZ = (0.0, 10.0)  # the plots' frequency axis: the label's default (no campaign.yaml here)
RUN_IDS = {1: RUN_ID, 2: "rep01"}  # live; a replay of a file without campaign metadata: its stem
TABLE = (
    Channel(name="force", quantity="force", unit="N", node="pan-head", input="load_cell",
            reference=True),
    Channel(name="displacement", quantity="displacement", unit="m", node="pan-head",
            input="encoder"),
    Channel(name="tip", quantity="acceleration", unit="m/s^2", node="bar-vertical"),
    Channel(name="frame", quantity="velocity", unit="mm/s", node="frame"),
)
LIMITS = Limits(max_force_n=100.0, max_displacement_m=0.1, max_drive_v=10.0,
                max_drive_slew_v_per_s=1e4)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A 6.5 s chirp (1-10 Hz, 5 N) on the simulated pantograph with a tip accelerometer and a
    frame velocity sensor, recorded to HDF5 and to .rrd through the hub; then replayed. The run
    (7.3 s) fits in the loop's ring (`RING_S`), so the live view, a lossy reader, is never
    overtaken however slow its child is on this host (a 12.8 s run missed rows 3 times in 5
    alone on an idle box)."""
    tmp = tmp_path_factory.mktemp("live-responses")
    chirp = ChirpConfig(f_start_hz=1.0, f_stop_hz=10.0, duration_s=6.5, fade_in_s=0.5,
                        fade_out_s=0.3)
    assert chirp.total_s + 0.1 < RING_S
    h5, rrd, replayed = tmp / "rep01.h5", tmp / "run.rrd", tmp / "replay.rrd"
    backend = SimBackend(load_plant(ROOT / "configs/plant/pantograph.yaml"), "safe", seed=1,
                         channels=list(TABLE))
    with LiveHub(HubOptions(rrd=rrd, port=free_port())) as hub:
        target = hub.start("responses")
        assert target is not None
        view = LiveView(target, RunLabel(RUN_ID, 1, 5.0, chirp.total_s, str(h5)))
        result = run_once(backend, Excitation(chirp, ControlConfig(), 5.0, 1e-3),
                          Recorder(h5, config_yaml="", metadata={}), limits=LIMITS,
                          realtime=False, ramp_s=0.1, sinks=[view], table=TABLE)
    assert result.status == "complete", result.reason
    assert (view.missed, view.muted) == (0, False)
    with LiveHub(HubOptions(rrd=replayed, port=free_port())) as hub:
        target = hub.start("replay")
        assert target is not None
        assert replay([h5], target) == len(read_run(h5).samples)
    return h5, rrd, replayed


def test_the_responses_of_the_table_are_the_live_views(recorded) -> None:
    assert live_responses(TABLE) == (
        LiveResponse("tip", "acceleration", "m/s^2", "ch_tip"),
        LiveResponse("frame", "velocity", "m/s", "ch_frame"))


@pytest.mark.parametrize("which", [1, 2], ids=["live", "replay"])
def test_each_response_is_streamed_sample_for_sample(recorded, which: int) -> None:
    run = read_run(recorded[0])
    found = read_rrd(recorded[which])
    run_id = RUN_IDS[which]
    expected_ns = np.round(run.column("time_s") * 1e9).astype(np.int64)
    for name in ("tip", "frame"):
        times, values = scalars(found[response_path(name, run_id)])
        np.testing.assert_array_equal(times, expected_ns)
        np.testing.assert_array_equal(values, run.column(f"ch_{name}"))
        assert np.std(values) > 0, f"{name}: a response that moves"


@pytest.mark.parametrize("which", [1, 2], ids=["live", "replay"])
def test_each_response_s_welch_frf_and_coherence_are_drawn_at_the_end(recorded,
                                                                      which: int) -> None:
    """The drawn FRF of each response is scipy's H1 of the run file's columns (the same Welch
    settings as the driven point's, `welch_frf`), within float32 plot coordinates."""
    run = read_run(recorded[0])
    found = read_rrd(recorded[which])
    run_id = RUN_IDS[which]
    driven = welch_frf(recorded[0])
    quantities = {"tip": "acceleration_db", "frame": "velocity_db"}
    for name, quantity in quantities.items():
        magnitude = found[response_frf_path(name, "magnitude_db", run_id)]
        assert all(static for static, _ in magnitude)
        est = frf_with_coherence(run.column("force_n"), run.column(f"ch_{name}"), 1e3,
                                 band_hz=(float(driven.f_hz[0]), float(driven.f_hz[-1])),
                                 resolution_hz=float(driven.f_hz[1] - driven.f_hz[0]))
        f_hz, db = curve(magnitude, quantity, BAND_HZ)
        lo, hi = QUANTITIES[quantity].span
        expect = np.clip(20 * np.log10(np.abs(np.interp(f_hz, est.f_hz, est.h))), lo, hi)
        np.testing.assert_allclose(db, expect, atol=2e-3)
        assert np.ptp(db) > 10, f"{name}: a resonance in the band, inside the plot's span"
        f_c, coherence = curve(found[response_frf_path(name, "coherence", run_id)],
                               "coherence", BAND_HZ)
        np.testing.assert_allclose(coherence, np.interp(f_c, est.f_hz, est.coherence),
                                   atol=1e-4)
        assert f"{response_frf_path(name, 'magnitude_db', run_id)}/axes/grid" in found


def test_the_layout_has_a_tab_per_response() -> None:
    names = _names(blueprint(RUN_ID, live_responses(TABLE)))
    for name in ("tip (m/s^2)", "frame (m/s)", "tip |H| (dB re 1 (m/s^2)/N) vs Hz · safe",
                 "frame coherence (1) vs Hz · safe"):
        assert name in names
    assert not any("tip" in n for n in _names(blueprint(RUN_ID)))  # without: no tab of them


def _names(bp) -> list[str]:
    """The names of every container and view of a layout."""
    names = []

    def walk(item) -> None:
        names.append(str(getattr(item, "name", "")))
        for child in getattr(item, "contents", None) or []:
            walk(child)

    walk(bp.root_container)
    return names
