"""The HDF5 recorder: the layout (start record, channels, samples, stop record) read back with raw
h5py, aborted runs, every way a run ends, never overwriting, metadata types, a full disk
(RLIMIT_FSIZE in a child process), and a real SIGKILL of a child process in a real-time run."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from analysis.dataset import read_run
from rig.backends.base import BusStats, Sample
from rig.loop.channels import CHANNELS, COLUMN
from rig.loop.cycle import RunResult, StartRecord, run_once
from rig.loop.limits import Limits
from rig.recorder import CHUNK_ROWS, Recorder, RecorderError
from rig.testing.fakes import LinearBackend, SineStimulus
from sim.schema.runfile import FORMAT, FORMAT_VERSION

LIMITS = Limits(max_force_n=50.0, max_displacement_m=0.1, max_drive_v=5.0,
                max_drive_slew_v_per_s=1000.0)
CONFIG = "campaign: démo\nlevels_n: [1, 3, 5]\n" + "# padding\n" * 8000  # > 64 kB, not ASCII


class Capture:
    """A second lossless sink: what the recorder should have written."""

    name, lossless = "capture", True

    def __init__(self) -> None:
        self.blocks: list[np.ndarray] = []

    def begin(self, start: StartRecord) -> None: ...

    def consume(self, rows: np.ndarray) -> None:
        self.blocks.append(rows)

    def flush(self) -> None: ...

    def end(self, result: RunResult) -> None: ...


def record(path: Path, *, stimulus: SineStimulus | None = None, limits: Limits = LIMITS,
           realtime: bool = False) -> tuple[RunResult, np.ndarray, Recorder]:
    recorder = Recorder(path, config_yaml=CONFIG,
                        metadata={"scenario": "safe", "level_n": 3.0, "repetition": 2,
                                  "learning": True})
    capture = Capture()
    result = run_once(LinearBackend(), stimulus or SineStimulus(duration_s=2.5), recorder,
                      limits=limits, realtime=realtime, ramp_s=0.05, sinks=[capture])
    return result, np.concatenate(capture.blocks), recorder


def test_a_complete_run_file_holds_start_channels_samples_and_stop(tmp_path: Path) -> None:
    t_before = time.time()
    result, rows, _ = record(tmp_path / "run.h5")
    assert result.status == "complete" and result.cycles == 2551
    with h5py.File(tmp_path / "run.h5", "r", swmr=True) as f:
        assert f.attrs["format"] == FORMAT and f.attrs["format_version"] == FORMAT_VERSION
        samples = f["samples"]
        assert samples.chunks == (CHUNK_ROWS, len(CHANNELS))
        assert samples.maxshape == (None, len(CHANNELS)) and samples.dtype == np.float64
        np.testing.assert_array_equal(samples[()], rows)  # every row, bit for bit
        assert list(samples.attrs["columns"]) == [c.name for c in CHANNELS]
        assert list(samples.attrs["units"]) == [c.unit for c in CHANNELS]
        assert list(samples.attrs["descriptions"]) == [c.description for c in CHANNELS]
        assert list(samples.attrs["dtypes"]) == ["float64"] * len(CHANNELS)
        start = f["start"].attrs
        assert t_before <= start["start_time_unix_s"] <= time.time()
        assert start["start_time_utc"].endswith("+00:00")
        assert (start["mode"], start["cycle_s"], start["ramp_s"]) == ("virtual", 1e-3, 0.05)
        assert start["backend_kind"] == "fake" and "linear fake" in start["backend_description"]
        assert f["start/backend_details"].attrs["gain_n_per_v"] == "2.0"
        assert start["limit_max_force_n"] == 50.0 and start["limit_max_bad_cycles"] == 10
        assert start["software_h5py"] == h5py.version.version
        assert start["software_rig"] == "0.1.0"
        assert f["start/config_yaml"].asstr()[()] == CONFIG
        assert dict(f["start/metadata"].attrs) == {"scenario": "safe", "level_n": 3.0,
                                                   "repetition": 2, "learning": True}
        stop = f["stop"].attrs
        assert (stop["status"], stop["reason"]) == (b"complete", b"")
        assert (stop["cycles"], stop["rows"], stop["rows_not_recorded"]) == (2551, 2551, 0)
        assert stop["ramp_start_cycle"] == 2501 and stop["rows_dropped"] == 0
        assert stop["end_time_unix_s"] >= start["start_time_unix_s"]
        assert stop["lateness_cycles"] == 0 and stop["loop_sched_fifo_priority"] == -1
        assert math.isnan(stop["control_max_deviation_db"])
        assert stop["loop_thread_notes"] == b"virtual time: no real-time settings"


def test_an_aborted_run_file_says_why(tmp_path: Path) -> None:
    limits = LIMITS.model_copy(update={"max_force_n": 1.5})
    result, rows, _ = record(tmp_path / "run.h5", limits=limits)
    assert result.status == "aborted"
    with h5py.File(tmp_path / "run.h5", "r", swmr=True) as f:
        stop = f["stop"].attrs
        assert stop["status"] == b"aborted"
        assert stop["reason"].decode() == result.reason
        assert result.reason.startswith("force limit: ")
        assert f["samples"].shape == rows.shape == (result.cycles, len(CHANNELS))


def test_a_real_time_run_records_its_lateness_summary(tmp_path: Path) -> None:
    result, rows, _ = record(tmp_path / "run.h5", stimulus=SineStimulus(duration_s=0.3),
                             realtime=True)
    with h5py.File(tmp_path / "run.h5", "r", swmr=True) as f:
        stop, lat = f["stop"].attrs, result.lateness
        assert f["start"].attrs["mode"] == "realtime"
        assert stop["lateness_cycles"] == lat.cycles == result.cycles
        assert stop["lateness_max_s"] == lat.max_s == pytest.approx(
            rows[:, COLUMN["lateness_s"]].max(), abs=1e-9)
        assert stop["lateness_p99_s"] == lat.p99_s and stop["late_by_period"] == lat.late_by_period
        assert stop["lateness_within_tolerance"] == lat.within_tolerance
        assert stop["lateness_tolerance_s"] == 200e-6


def test_control_quality_goes_into_the_stop_record(tmp_path: Path) -> None:
    class Reports(SineStimulus):
        def control_quality_db(self) -> tuple[float, float]:
            return 0.31, 0.07

    record(tmp_path / "run.h5", stimulus=Reports(duration_s=0.1))
    with h5py.File(tmp_path / "run.h5", "r", swmr=True) as f:
        stop = f["stop"].attrs
        assert (stop["control_max_deviation_db"], stop["control_rms_deviation_db"]) == (0.31, 0.07)


def test_an_existing_file_is_never_overwritten(tmp_path: Path) -> None:
    path = tmp_path / "run.h5"
    path.write_bytes(b"a complete run")
    with pytest.raises(RecorderError, match=r"path: expected a new file .* got existing .*run\.h5"):
        Recorder(path, config_yaml="", metadata={})
    later = tmp_path / "later.h5"
    recorder = Recorder(later, config_yaml="", metadata={})
    later.write_bytes(b"appeared meanwhile")
    backend = LinearBackend()
    with pytest.raises(FileExistsError):
        run_once(backend, SineStimulus(), recorder, limits=LIMITS, realtime=False, ramp_s=0.0)
    assert later.read_bytes() == b"appeared meanwhile" and backend.closes == 1


def test_a_finished_run_file_is_not_touched_again(tmp_path: Path) -> None:
    result, _, recorder = record(tmp_path / "run.h5", stimulus=SineStimulus(duration_s=0.1))
    before = (tmp_path / "run.h5").read_bytes()
    recorder.end(result)
    recorder.flush()
    assert (tmp_path / "run.h5").read_bytes() == before


@pytest.mark.parametrize(("metadata", "match"), [
    ({"levels": [1, 2]}, r"metadata\['levels'\]: expected str, int, float or bool, got list"),
    ({"x": None}, r"metadata\['x'\]: .* got NoneType"),
    ({"nested": {"a": 1}}, r"metadata\['nested'\]: .* got dict"),
])
def test_metadata_of_other_types_is_refused(tmp_path: Path, metadata: dict, match: str) -> None:
    with pytest.raises(RecorderError, match=match):
        Recorder(tmp_path / "run.h5", config_yaml="", metadata=metadata)
    assert not (tmp_path / "run.h5").exists()


CHILD_DISK_FULL = """
import json, resource, signal, sys
import rig.loop.sinks
from rig.backends.base import Sample
from rig.testing.fakes import LinearBackend, SineStimulus
from rig.loop.limits import Limits
from rig.loop.cycle import run_once
from rig.recorder import Recorder
rig.loop.sinks.FLUSH_S = 0.0   # flush after every block, so that some rows are on disk
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # writes past the limit fail with EFBIG
recorder = Recorder(sys.argv[1], config_yaml="x: 1\\n", metadata={})
resource.setrlimit(resource.RLIMIT_FSIZE, (3_000_000, resource.RLIM_INFINITY))
limits = Limits(max_force_n=50, max_displacement_m=0.1, max_drive_v=5, max_drive_slew_v_per_s=1e3)
result = run_once(LinearBackend(keep_drives=False), SineStimulus(duration_s=600.0), recorder,
                  limits=limits, realtime=False, ramp_s=0.05)
print(json.dumps({"end_status": result.end_status, "cycles": result.cycles}))
"""


def test_a_full_disk_aborts_the_run_and_leaves_a_readable_file(tmp_path: Path) -> None:
    """A real write failure: the child may write at most 3 MB per file (RLIMIT_FSIZE)."""
    path = tmp_path / "run.h5"
    child = subprocess.run([sys.executable, "-c", CHILD_DISK_FULL, str(path)],
                           capture_output=True, text=True, timeout=120, check=False)
    assert child.returncode == 0, child.stderr
    out = json.loads(child.stdout)
    assert out["end_status"].startswith("aborted: recorder failed: OSError: [Errno 27] cannot "
                                        f"write {path}: disk full (File too large)")
    assert os.path.getsize(path) <= 3_000_000
    run = read_run(path)
    assert run.status == "aborted" and run.end_status == out["end_status"][:len(run.end_status)]
    rows = len(run.samples)
    assert 0 < rows < out["cycles"] < 600_000
    assert (run.stop["rows"], run.stop["cycles"]) == (rows, out["cycles"])
    assert run.stop["rows_not_recorded"] == out["cycles"] - rows
    # only good rows: the first `rows` cycles, none missing, none left at the NaN fill value
    np.testing.assert_allclose(run.column("time_s"), np.arange(rows) * 1e-3, rtol=0, atol=1e-9)
    assert not np.isnan(run.samples).any()


CHILD_FULL_AT_BEGIN = """
import json, resource, signal, sys
from rig.testing.fakes import LinearBackend, SineStimulus
from rig.loop.limits import Limits
from rig.loop.cycle import run_once
from rig.recorder import Recorder
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # writes past the limit fail with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (0, resource.RLIM_INFINITY))   # not a byte
limits = Limits(max_force_n=50, max_displacement_m=0.1, max_drive_v=5, max_drive_slew_v_per_s=1e3)
try:
    run_once(LinearBackend(), SineStimulus(duration_s=1.0),
             Recorder(sys.argv[1], config_yaml="x: 1\\n", metadata={}),
             limits=limits, realtime=False, ramp_s=0.05)
except OSError as exc:
    print(json.dumps({"error": str(exc)}))
"""


def test_a_disk_full_before_the_first_row_leaves_no_file_and_names_it(tmp_path: Path) -> None:
    # it left a zero-byte file where the run's file goes, and the error named no file
    path = tmp_path / "run.h5"
    child = subprocess.run([sys.executable, "-c", CHILD_FULL_AT_BEGIN, str(path)],
                           capture_output=True, text=True, timeout=120, check=False)
    assert child.returncode == 0, child.stderr
    assert json.loads(child.stdout) == {
        "error": f"[Errno 27] cannot write {path}: disk full (File too large)"}
    assert not path.exists()


CHILD_KILLED = """
import sys, time
from rig.backends.base import Sample
from rig.testing.fakes import LinearBackend, SineStimulus
from rig.loop.limits import Limits
from rig.loop.cycle import run_once
from rig.recorder import Recorder
limits = Limits(max_force_n=50, max_displacement_m=0.1, max_drive_v=5, max_drive_slew_v_per_s=1e3)
first = run_once(LinearBackend(), SineStimulus(duration_s=1.0),
                 Recorder(sys.argv[1], config_yaml="run: 1\\n",
                          metadata={"run": 1, "feedforward": True}),
                 limits=limits, realtime=False, ramp_s=0.05)
print(first.end_status, flush=True)
run_once(LinearBackend(), SineStimulus(duration_s=60.0),
         Recorder(sys.argv[2], config_yaml="run: 2\\n",
                  metadata={"run": 2, "feedforward": False}),
         limits=limits, realtime=True, ramp_s=0.05)
"""


@pytest.mark.slow
def test_a_sigkill_leaves_complete_runs_intact_and_the_killed_run_readable(tmp_path: Path
                                                                           ) -> None:
    done, killed = tmp_path / "done.h5", tmp_path / "killed.h5"
    child = subprocess.Popen([sys.executable, "-c", CHILD_KILLED, str(done), str(killed)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "complete"
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # follow the run being written (SWMR), as a viewer
            if killed.exists():
                try:
                    if len(read_run(killed).samples) >= 1500:
                        break
                except Exception:
                    pass  # the file is being created
            time.sleep(0.05)
        time.sleep(0.37)  # at some point between two flushes
        kill_time = time.time()
        os.kill(child.pid, signal.SIGKILL)
        child.wait(10)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL
    first = read_run(done)
    assert first.end_status == "complete" and len(first.samples) == first.stop["cycles"] == 1051
    run = read_run(killed)
    assert run.status == "incomplete" and run.end_status == "incomplete" and run.stop == {}
    assert run.metadata == {"run": 2, "feedforward": False} and run.config_yaml == "run: 2\n"
    rows = len(run.samples)
    np.testing.assert_allclose(run.column("time_s"), np.arange(rows) * 1e-3, rtol=0, atol=1e-9)
    assert not np.isnan(run.samples).any()
    # the last row on disk started (wall clock) at most 1 s before the kill
    last_row_wall = (run.start["start_time_unix_s"] + run.column("time_s")[-1]
                     + run.column("lateness_s")[-1])
    print(f"lost before the kill: {kill_time - last_row_wall:.3f} s")
    assert 0 < kill_time - last_row_wall <= 1.0
    # the HDF5 tools of a stable Debian (hdf5-tools 1.10.8) read both (objects of format 1.10);
    # the killed file is still marked open for writing (SWMR), which HDF5's own `h5clear -s`
    # clears (on a copy: our reader needs no such step)
    _h5dump_reads(done)
    assert _h5dump(killed).returncode == 1
    cleared = tmp_path / "killed-cleared.h5"
    shutil.copy(killed, cleared)
    subprocess.run(["h5clear", "-s", str(cleared)], check=True)
    _h5dump_reads(cleared)


def _h5dump(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["h5dump", "-H", str(path)], capture_output=True, text=True)


def _h5dump_reads(path: Path) -> None:
    """`h5dump -H` (Debian's hdf5-tools, HDF5 1.10) prints the run file's whole structure."""
    dump = _h5dump(path)
    assert dump.returncode == 0, dump.stderr
    for name in ('GROUP "start"', 'ATTRIBUTE "feedforward"', 'DATASET "samples"',
                 'DATASET "config_yaml"'):
        assert name in dump.stdout, name


class FailingSink(Capture):
    name = "live"

    def consume(self, rows: np.ndarray) -> None:
        raise RuntimeError("viewer gone")


class BackendFault(LinearBackend):
    def exchange(self, drive_v: float) -> Sample:
        if self.exchanges == 300:
            raise OSError("link down")
        return super().exchange(drive_v)


class StimulusFault(SineStimulus):
    def step(self, force_n: float) -> float:
        if self.steps == 300:
            raise ValueError("diverged")
        return super().step(force_n)


@pytest.mark.parametrize(("exit_kind", "expected"), [
    ("limit", r"aborted: drive limit: .*"),
    ("stop", r"aborted: stop requested"),
    ("backend", r"aborted: backend fault: OSError: link down"),
    ("stimulus", r"aborted: stimulus failed: ValueError: diverged"),
    ("sink", r"aborted: live failed: RuntimeError: viewer gone"),
])
def test_every_exit_leaves_a_closed_readable_file_with_its_end_status(
        tmp_path: Path, exit_kind: str, expected: str) -> None:
    stop = threading.Event()
    if exit_kind == "stop":
        stop.set()
    limits = LIMITS.model_copy(update={"max_drive_v": 0.5}) if exit_kind == "limit" else LIMITS
    backend = BackendFault() if exit_kind == "backend" else LinearBackend()
    stimulus = (StimulusFault if exit_kind == "stimulus" else SineStimulus)(duration_s=30.0)
    sinks = [FailingSink()] if exit_kind == "sink" else []
    path = tmp_path / "run.h5"
    result = run_once(backend, stimulus, Recorder(path, config_yaml="", metadata={}),
                      limits=limits, realtime=False, ramp_s=0.05, stop=stop, sinks=sinks)
    run = read_run(path)  # opens, so the writer closed it
    assert run.end_status == result.end_status
    assert re.fullmatch(expected, run.end_status), run.end_status
    assert len(run.samples) == result.cycles == run.stop["rows"]


class CountingBackend(LinearBackend):
    """A backend on a bus (`CountsBus`): counts its exchanges, and one more frame at close."""

    def __init__(self) -> None:
        super().__init__()
        self.stats = BusStats()

    def exchange(self, drive_v: float):
        self.stats.cycles += 1
        self.stats.lost_frames += self.stats.cycles % 100 == 0
        return super().exchange(drive_v)

    def close(self) -> None:
        super().close()
        self.stats.state_checks += 1


def test_the_stop_record_has_the_bus_counts_read_after_close(tmp_path: Path) -> None:
    backend = CountingBackend()
    run_once(backend, SineStimulus(duration_s=1.0), Recorder(tmp_path / "bus.h5", config_yaml="",
             metadata={}), limits=LIMITS, realtime=False, ramp_s=0.05)
    stop = read_run(tmp_path / "bus.h5").stop
    assert {k: v for k, v in stop.items() if k.startswith("bus_")} == {
        "bus_cycles": backend.exchanges, "bus_lost_frames": backend.exchanges // 100,
        "bus_wkc_errors": 0, "bus_late_replies": 0, "bus_state_checks": 1,
        "bus_status_errors": 0}
    run_once(LinearBackend(), SineStimulus(duration_s=0.1), Recorder(
        tmp_path / "no-bus.h5", config_yaml="", metadata={}), limits=LIMITS, realtime=False,
        ramp_s=0.05)
    stop = read_run(tmp_path / "no-bus.h5").stop
    assert {stop[f"bus_{name}"] for name in ("cycles", "lost_frames", "wkc_errors",
                                             "late_replies", "state_checks",
                                             "status_errors")} == {-1}
