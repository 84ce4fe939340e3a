"""Reading run files: files written by hand as docs/hdf5-format.md describes them (complete,
aborted, incomplete), bad files, and one round trip through the real recorder."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from analysis.dataset import RunFileError, is_complete, read_run, read_status

COLUMNS = ["time_s", "force_n", "ok"]


def write_run_file(path: Path, *, status: str = "complete", reason: str = "",
                   version: int | None = 1, fmt: str | None = "rig.run", rows: int = 5,
                   samples: bool = True) -> np.ndarray:
    """A minimal run file with the documented layout; returns the samples written."""
    data = np.column_stack([np.arange(rows) * 1e-3, np.linspace(0, 1, rows), np.ones(rows)])
    with h5py.File(path, "w", libver="latest") as f:
        if fmt is not None:
            f.attrs["format"] = fmt
        if version is not None:
            f.attrs["format_version"] = version
        start = f.create_group("start")
        start.attrs["cycle_s"] = 1e-3
        start.attrs["mode"] = "virtual"
        start.create_dataset("config_yaml", data="levels_n: [1, 3]\n",
                             dtype=h5py.string_dtype())
        start.create_group("metadata").attrs["scenario"] = "safe"
        if samples:
            ds = f.create_dataset("samples", data=data, maxshape=(None, 3), chunks=(4, 3))
            ds.attrs["columns"] = COLUMNS
            ds.attrs["units"] = ["s", "N", "1"]
            ds.attrs["descriptions"] = ["time", "force", "fresh"]
        stop = f.create_group("stop")
        stop.attrs.create("status", np.bytes_(status), dtype="S16")
        stop.attrs.create("reason", np.bytes_(reason.encode()), dtype="S1024")
        stop.attrs.create("cycles", rows if status != "running" else -1, dtype="i8")
    return data


def test_a_complete_run_is_read_whole(tmp_path: Path) -> None:
    data = write_run_file(tmp_path / "run.h5")
    run = read_run(tmp_path / "run.h5")
    assert (run.status, run.reason, run.end_status) == ("complete", "", "complete")
    assert run.format_version == 1 and run.columns == tuple(COLUMNS)
    np.testing.assert_array_equal(run.samples, data)
    np.testing.assert_array_equal(run.column("force_n"), data[:, 1])
    assert run.unit("force_n") == "N" and run.descriptions[2] == "fresh"
    assert run.cycle_s == 1e-3 and run.start["mode"] == "virtual"
    assert run.metadata == {"scenario": "safe"} and run.config_yaml == "levels_n: [1, 3]\n"
    assert run.stop == {"status": "complete", "reason": "", "cycles": 5}
    assert read_status(tmp_path / "run.h5") == "complete" and is_complete(tmp_path / "run.h5")


def test_an_aborted_run_says_why(tmp_path: Path) -> None:
    write_run_file(tmp_path / "run.h5", status="aborted", reason="force limit: 16 N > 15 N (ü)")
    run = read_run(tmp_path / "run.h5")
    assert run.end_status == "aborted: force limit: 16 N > 15 N (ü)"
    assert read_status(tmp_path / "run.h5") == run.end_status
    assert not is_complete(tmp_path / "run.h5")


def test_a_run_still_marked_running_is_incomplete(tmp_path: Path) -> None:
    write_run_file(tmp_path / "run.h5", status="running", rows=3)
    run = read_run(tmp_path / "run.h5")
    assert (run.status, run.end_status, run.stop) == ("incomplete", "incomplete", {})
    assert len(run.samples) == 3
    assert read_status(tmp_path / "run.h5") == "incomplete"
    assert not is_complete(tmp_path / "run.h5")


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"fmt": None}, r"format: expected 'rig.run', got None"),
    ({"fmt": "other"}, r"format: expected 'rig.run', got 'other'"),
    ({"version": 3}, r"format_version: expected one of \[1, 2\], got 3"),
    ({"version": None}, r"format_version: expected one of \[1, 2\], got None"),
    ({"samples": False}, r"missing object: .*samples"),
])
def test_bad_run_files_are_refused(tmp_path: Path, kwargs: dict, match: str) -> None:
    write_run_file(tmp_path / "run.h5", **kwargs)
    with pytest.raises(RunFileError, match=match):
        read_run(tmp_path / "run.h5")


def test_a_file_that_is_not_hdf5_is_refused_and_not_complete(tmp_path: Path) -> None:
    (tmp_path / "notes.h5").write_text("not a run")
    with pytest.raises(RunFileError, match=r"notes\.h5: cannot open as HDF5"):
        read_run(tmp_path / "notes.h5")
    assert not is_complete(tmp_path / "notes.h5")
    assert not is_complete(tmp_path / "missing.h5")


def test_an_unknown_column_is_named(tmp_path: Path) -> None:
    write_run_file(tmp_path / "run.h5")
    with pytest.raises(RunFileError,
                       match=r"column: expected one of \['time_s', 'force_n', 'ok'\], got 'x'"):
        read_run(tmp_path / "run.h5").column("x")


def test_a_file_written_by_the_recorder_reads_back(tmp_path: Path) -> None:
    from rig.loop.channels import CHANNELS
    from rig.loop.cycle import run_once
    from rig.loop.limits import Limits
    from rig.recorder import Recorder
    from rig.testing.fakes import LinearBackend, SineStimulus

    limits = Limits(max_force_n=50.0, max_displacement_m=0.1, max_drive_v=5.0,
                    max_drive_slew_v_per_s=1e3)
    result = run_once(LinearBackend(), SineStimulus(duration_s=0.2),
                      Recorder(tmp_path / "run.h5", config_yaml="a: 1\n", metadata={"rep": 1}),
                      limits=limits, realtime=False, ramp_s=0.01)
    run = read_run(tmp_path / "run.h5")
    assert run.end_status == result.end_status == "complete"
    assert run.columns == tuple(c.name for c in CHANNELS)
    assert run.units == tuple(c.unit for c in CHANNELS)
    assert len(run.samples) == result.cycles == run.stop["rows"]
    assert run.stop["lateness_cycles"] == 0 and run.metadata == {"rep": 1}
    np.testing.assert_allclose(run.column("time_s"), np.arange(result.cycles) * 1e-3, atol=1e-12)


# -- the format's one owner (sim.schema.runfile) ---------------------------------------------------
def test_the_stop_record_counts_every_field_of_the_bus():
    from dataclasses import fields

    from rig.backends.base import BusStats
    from sim.schema.runfile import BUS_COUNTS, STOP_FIELDS

    assert tuple(f.name for f in fields(BusStats)) == BUS_COUNTS
    assert all(f"bus_{name}" in STOP_FIELDS for name in BUS_COUNTS)


def test_run_metadata_round_trips_and_names_a_bad_key():
    from sim.schema.runfile import RunMetadata

    meta = RunMetadata(campaign="c", run_id="safe/L1-1N/rep01", scenario="safe", level_index=1,
                       level_n=1.0, repetition=1, seed=7, friction_force_n=15.0, damaged="false",
                       feedforward=True)
    assert RunMetadata.from_attrs(meta.to_attrs()) == meta
    assert meta.truth is False
    bad = {**meta.to_attrs(), "repetition": "x"}
    with pytest.raises(RunFileError, match=r"^f.h5: metadata.repetition: expected int, got 'x'$"):
        RunMetadata.from_attrs(bad, "f.h5")
    with pytest.raises(RunFileError, match=r"metadata.level_n: missing"):
        RunMetadata.from_attrs({k: v for k, v in meta.to_attrs().items() if k != "level_n"})
    with pytest.raises(RunFileError, match=r"metadata.damaged: expected 'true', 'false' or"):
        RunMetadata.from_attrs({**meta.to_attrs(), "damaged": "maybe"})
