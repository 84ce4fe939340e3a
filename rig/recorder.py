"""The run file's writer: one HDF5 file per run, written while the run goes (format:
`sim.schema.runfile`, layout: docs/hdf5-format.md).

    recorder = Recorder(path, config_yaml=resolved_yaml, metadata={"scenario": "safe", ...})
    result = run_once(backend, stimulus, recorder, limits=..., realtime=..., ramp_s=...)

`run_once` drives it, like a bluesky run (start, descriptors, data, stop):
- `begin(start)`: creates the file (an existing path is an error: a run file is never overwritten or
  touched again), writes the start record (resolved configuration as YAML text, software versions,
  backend identity, start time, limits, caller metadata), the channel descriptions, the empty
  `samples` dataset and the stop record's attributes with placeholders (status `running`); then
  switches to SWMR. From then on nothing is created: rows are appended and the stop record is
  overwritten in place, so that it can still be written when the disk is full. If `begin` fails
  (a full disk), the file is removed (it holds no row; a half-made file must not look like a run)
  and the error is an OSError naming the file and saying "disk full".
- `consume(rows)` (the sink thread): appends a block to `samples`; `flush()` about twice a second.
  What was flushed survives a SIGKILL of the process; readers open the file with `swmr=True`.
- `end(result)`: writes the stop record (status, reason, end time, counts, lateness summary, control
  quality, the bus's counts), flushes and closes. After a failed write it first shrinks `samples`
  to the rows of the last good flush, so that the file holds only rows known to be on disk.
"""

from __future__ import annotations

import errno
import os
import platform
import re
import shutil
from collections.abc import Mapping
from dataclasses import astuple, fields
from datetime import UTC, datetime
from importlib.metadata import version as package_version
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from rig.backends.base import BusStats
from sim.schema.channels import table_json
from sim.schema.runfile import (
    BACKEND_DETAILS,
    CONFIG_YAML,
    FORMAT,
    FORMAT_VERSION,
    HDF5_LIBVER,
    METADATA,
    SAMPLES,
    START,
    STOP,
    STOP_FIELDS,
)
from sim.schema.runfile import CHANNELS as CHANNELS_JSON

if TYPE_CHECKING:
    from rig.loop.sinks import RunResult, StartRecord

__all__ = ["Recorder", "RecorderError"]

CHUNK_ROWS = 1024
START_RESERVE_BYTES = 1 << 20
"""Free space a run file needs beyond its rows (start record, HDF5's metadata), bytes."""
_DISK_FULL = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT}


class RecorderError(ValueError):
    """A recorder parameter is invalid (the path exists, metadata of an unsupported type)."""


def _fixed(text: str, dtype: str) -> np.bytes_:
    """UTF-8 `text` cut to fit the fixed-length string `dtype` ("S1024"), marked with "..."."""
    size = int(dtype[1:])
    raw = text.encode()
    if len(raw) > size:
        raw = raw[:size - 3].decode(errors="ignore").encode() + b"..."
    return np.bytes_(raw)


def _write_error(path: Path, exc: Exception) -> OSError:
    """An OSError naming the file and, for ENOSPC/EFBIG/EDQUOT, saying "disk full"."""
    code = getattr(exc, "errno", None)
    if code is None:
        found = re.search(r"errno = (\d+)", str(exc))
        code = int(found.group(1)) if found else None
    if code in _DISK_FULL:
        return OSError(code, f"cannot write {path}: disk full ({os.strerror(code)})")
    first = str(exc).strip().splitlines()
    return OSError(code, f"cannot write {path}: {first[0] if first else type(exc).__name__}")


def _close(f: h5py.File) -> None:
    """Close `f`, also after a failed write (HDF5 reports it once more on the first close)."""
    try:
        f.close()
    except Exception:
        f.close()


class Recorder:
    """Writes one run into the HDF5 file at `path` (see the module docstring)."""

    name = "recorder"
    lossless = True

    def __init__(self, path: str | Path, *, config_yaml: str,
                 metadata: Mapping[str, str | int | float | bool],
                 expected_rows: int = 0) -> None:
        self.path = Path(path)
        self.expected_rows = expected_rows  # the run's length in rows, for the space check
        if self.path.exists():
            raise RecorderError(f"path: expected a new file (run files are never overwritten), "
                                f"got existing {self.path}")
        for key, value in metadata.items():
            if not isinstance(value, str | int | float | bool):
                raise RecorderError(f"metadata[{key!r}]: expected str, int, float or bool, "
                                    f"got {type(value).__name__}")
        self.config_yaml = config_yaml
        self.metadata = dict(metadata)
        self.rows = 0            # rows appended to `samples`
        self.rows_flushed = 0    # rows covered by the last good flush
        self._file: h5py.File | None = None
        self._samples: h5py.Dataset | None = None
        self._failed = False

    def begin(self, start: StartRecord) -> None:
        """Create the file, write the start record, create every object, switch to SWMR. If any
        of it fails (a full disk) the file is removed: it holds no row yet, and a half-made file
        must not look like a run; a write failure is an OSError naming the file. Before all that,
        a disk without room for the whole run (`expected_rows` rows of the run's columns, and
        `START_RESERVE_BYTES`) is the same error: HDF5 can crash its process when the disk
        fills while the file is being made."""
        self._check_space(len(start.channels))
        os.close(os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))  # ours, new
        try:
            f = h5py.File(self.path, "w", libver=HDF5_LIBVER)
            try:
                self._write_start(f, start)
                f.swmr_mode = True
                f.flush()
            except BaseException:
                _close(f)
                raise
        except (OSError, RuntimeError) as exc:  # how h5py reports a failed write
            self.path.unlink(missing_ok=True)
            raise _write_error(self.path, exc) from exc
        except BaseException:
            self.path.unlink(missing_ok=True)
            raise
        self._file = f

    def _check_space(self, width: int) -> None:
        """An OSError (ENOSPC, naming the file) if the run's file would not fit on its disk."""
        needed = START_RESERVE_BYTES + self.expected_rows * width * 8
        free = shutil.disk_usage(self.path.parent).free
        if free < needed:
            raise OSError(errno.ENOSPC, f"cannot write {self.path}: disk full "
                                        f"({os.strerror(errno.ENOSPC)}: {free / 1e6:.3g} MB "
                                        f"free, the run needs about {needed / 1e6:.3g} MB)")

    def _write_start(self, f: h5py.File, start: StartRecord) -> None:
        """Everything that exists before the first row (before SWMR: nothing is created after)."""
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        s = f.create_group(START)
        s.attrs["start_time_unix_s"] = start.start_time_unix_s
        s.attrs["start_time_utc"] = datetime.fromtimestamp(start.start_time_unix_s, UTC).isoformat()
        s.attrs["mode"] = "realtime" if start.realtime else "virtual"
        s.attrs["cycle_s"] = start.backend.cycle_s
        s.attrs["ramp_s"] = start.ramp_s
        s.attrs["backend_kind"] = start.backend.kind
        s.attrs["backend_description"] = start.backend.description
        s.attrs["backend_drive_limit_v"] = start.backend.drive_limit_v
        for name, value in start.limits.model_dump().items():
            s.attrs[f"limit_{name}"] = value
        versions = {"rig": package_version("rig"), "python": platform.python_version(),
                    "numpy": np.__version__, "h5py": h5py.version.version,
                    "hdf5": h5py.version.hdf5_version}
        for name, version in versions.items():
            s.attrs[f"software_{name}"] = version
        f.create_dataset(CONFIG_YAML, data=self.config_yaml, dtype=h5py.string_dtype())
        details = f.create_group(BACKEND_DETAILS)
        for key, value in start.backend.details.items():
            details.attrs[key] = value
        meta = f.create_group(METADATA)
        for key, value in self.metadata.items():
            meta.attrs[key] = value
        f.create_dataset(CHANNELS_JSON, data=table_json(start.table), dtype=h5py.string_dtype())
        columns = start.channels
        width = len(columns)
        self._samples = f.create_dataset(SAMPLES, shape=(0, width), maxshape=(None, width),
                                         chunks=(CHUNK_ROWS, width), dtype="f8",
                                         fillvalue=np.nan)
        self._samples.attrs["columns"] = [c.name for c in columns]
        self._samples.attrs["units"] = [c.unit for c in columns]
        self._samples.attrs["descriptions"] = [c.description for c in columns]
        self._samples.attrs["dtypes"] = ["float64"] * width
        stop = f.create_group(STOP)
        for name, (dtype, placeholder) in STOP_FIELDS.items():
            value = _fixed(str(placeholder), dtype) if dtype.startswith("S") else placeholder
            stop.attrs.create(name, value, dtype=dtype)

    def consume(self, rows: np.ndarray) -> None:
        """Append a block of rows (the sink thread)."""
        if len(rows) == 0 or self._samples is None:
            return
        try:
            self._samples.resize(self.rows + len(rows), axis=0)
            self._samples[self.rows:] = rows
        except Exception as exc:
            self._failed = True
            raise _write_error(self.path, exc) from exc
        self.rows += len(rows)

    def flush(self) -> None:
        """Flush to the file: from now on these rows survive a kill."""
        if self._file is None:
            return
        try:
            self._file.flush()
        except Exception as exc:
            self._failed = True
            raise _write_error(self.path, exc) from exc
        self.rows_flushed = self.rows

    def end(self, result: RunResult) -> None:
        """Write the stop record, flush, close (also after a failure: then only the flushed rows
        are kept). Does nothing if `begin` did not succeed or `end` was already called."""
        f, self._file = self._file, None
        if f is None:
            return
        try:
            if self._failed and self._samples is not None:
                self._samples.resize(self.rows_flushed, axis=0)
                self.rows = self.rows_flushed
            self._write_stop(f[STOP], result)
            f.flush()
        finally:
            _close(f)

    def _write_stop(self, stop: h5py.Group, result: RunResult) -> None:
        """Overwrite the placeholders of the stop record in place (SWMR: no new objects)."""
        quality = result.control_quality_db or (np.nan, np.nan)
        lat, thread = result.lateness, result.thread
        values: dict[str, object] = {
            "status": result.status, "reason": result.reason, "cause": result.cause.value,
            "end_time_unix_s": result.end_time_unix_s,
            "end_time_utc": datetime.fromtimestamp(result.end_time_unix_s, UTC).isoformat(),
            "cycles": result.cycles, "rows": self.rows,
            "rows_not_recorded": result.cycles - self.rows,
            "ramp_start_cycle": result.ramp_start_cycle, "bad_cycles": result.bad_cycles,
            "max_consecutive_bad_cycles": result.max_consecutive_bad_cycles,
            "rows_dropped": result.rows_dropped, "lateness_cycles": lat.cycles,
            "lateness_p50_s": lat.p50_s, "lateness_p99_s": lat.p99_s,
            "lateness_max_s": lat.max_s, "lateness_tolerance_s": lat.tolerance_s,
            "lateness_within_tolerance": lat.within_tolerance,
            "late_by_period": lat.late_by_period,
            "control_max_deviation_db": quality[0], "control_rms_deviation_db": quality[1],
            "loop_sched_fifo_priority": -1 if thread.sched_fifo_priority is None
            else thread.sched_fifo_priority,
            "loop_cpu": -1 if thread.cpu is None else thread.cpu,
            "loop_thread_notes": thread.notes,
            "sink_errors": "; ".join(f"{k}: {v}" for k, v in result.sink_errors.items()),
            "channel_warnings": result.channel_warnings,
        }
        bus = astuple(result.bus) if result.bus is not None else (-1,) * len(fields(BusStats))
        values.update({f"bus_{f.name}": n for f, n in zip(fields(BusStats), bus, strict=True)})
        for name, value in values.items():
            dtype = STOP_FIELDS[name][0]
            data = _fixed(str(value), dtype) if dtype.startswith("S") else value
            stop.attrs.modify(name, np.asarray(data, dtype=dtype))
