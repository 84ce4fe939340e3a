"""The run file's reader (format: `sim.schema.runfile`, layout: docs/hdf5-format.md), without
importing `rig`.

    run = read_run("runs/safe/L1-1N/rep01.h5")
    run.end_status            # "complete" | "aborted: <reason>" | "incomplete"
    run.column("force_n")     # N, one value per cycle
    run.unit("force_n")       # "N"
    run.start["cycle_s"], run.stop["lateness_p99_s"], run.metadata["scenario"], run.config_yaml
    run.channels              # the channel table (`sim.schema.channels`): reference and responses

The channel table is `/start/channels` (format version 2); a file without one (version 1, or a
version-2 file of a recorder that predates the table) has `DEFAULT_TABLE`: the load cell's force
and the encoder's displacement. A table that is not one (bad JSON, a bad channel, not exactly one
reference) is a `RunFileError` naming the file and `start/channels`.

A run whose stop record still says `running` is *incomplete*: its writer was killed (or is still
writing); its rows are the ones flushed, which the recorder does about twice a second. Files are
opened in SWMR read mode: the only mode in which HDF5 opens a file whose SWMR writer never closed.
`read_status(path)` reads only the end status; `is_complete(path)` is False for anything else,
unreadable files included. `read_blocks(path, columns)` gives columns a block of rows at a time
(`BLOCK_ROWS`): what a run's length must not cost in memory (the campaign's profile learning).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import h5py
import numpy as np

from sim.schema.channels import DEFAULT_TABLE, Channel, table_from_json, validate_table
from sim.schema.runfile import (
    CHANNELS,
    CONFIG_YAML,
    FORMAT,
    METADATA,
    SAMPLES,
    START,
    STOP,
    SUPPORTED_VERSIONS,
    RunFileError,
    RunMetadata,
)

__all__ = ["BLOCK_ROWS", "Run", "RunFileError", "is_complete", "read_blocks", "read_run",
           "read_status"]

Status = Literal["complete", "aborted", "incomplete"]

BLOCK_ROWS = 65_536
"""Rows `read_blocks` reads at once (65 536 rows of the 11 columns of a run: 5.8 MB)."""


@dataclass(frozen=True)
class Run:
    """One run file, read whole: `samples` is (rows x channels), float64, in `columns` order."""

    path: Path
    format_version: int
    status: Status
    reason: str
    columns: tuple[str, ...]
    units: tuple[str, ...]
    descriptions: tuple[str, ...]
    samples: np.ndarray
    start: Mapping[str, Any]
    stop: Mapping[str, Any]      # empty for an incomplete run
    metadata: Mapping[str, Any]
    config_yaml: str
    channels: tuple[Channel, ...] = DEFAULT_TABLE

    @property
    def end_status(self) -> str:
        """`complete`, `aborted: <reason>` or `incomplete`."""
        return f"aborted: {self.reason}" if self.status == "aborted" else self.status

    def run_metadata(self) -> RunMetadata:
        """The campaign's metadata of this run, typed (`RunFileError` naming a bad key)."""
        return RunMetadata.from_attrs(self.metadata, str(self.path))

    @property
    def cycle_s(self) -> float:
        """The cycle period, s."""
        return float(self.start["cycle_s"])

    def column(self, name: str) -> np.ndarray:
        """The column `name` (a view into `samples`)."""
        return self.samples[:, self._index(name)]

    def unit(self, name: str) -> str:
        """The unit of column `name`."""
        return self.units[self._index(name)]

    def _index(self, name: str) -> int:
        return _column_index(self.columns, name)


def _column_index(columns: tuple[str, ...], name: str) -> int:
    try:
        return columns.index(name)
    except ValueError:
        raise RunFileError(f"column: expected one of {list(columns)}, got {name!r}") from None


def _plain(value: Any) -> Any:
    """HDF5 attribute value -> str, int, float, bool or list of str."""
    if isinstance(value, bytes | np.bytes_):
        return value.decode(errors="replace")
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _attrs(obj: h5py.Group | h5py.Dataset) -> dict[str, Any]:
    return {key: _plain(value) for key, value in obj.attrs.items()}


def _open(path: Path) -> h5py.File:
    """Open a run file read-only and check its format and version.

    A closed file opens normally, with HDF5's truncation check (a SWMR reader skips it, and the
    missing chunks of a truncated file would read as zeros). A file whose SWMR writer has not closed
    it (still writing, or killed) refuses that and is opened in SWMR read mode. A file shorter than
    HDF5 expects is refused if it says it is complete.
    """
    truncated = ""
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        truncated = str(exc) if "truncated" in str(exc) else ""
        try:
            f = h5py.File(path, "r", swmr=True)
        except (OSError, ValueError) as exc2:
            raise RunFileError(f"{path}: cannot open as HDF5: {exc2}") from None
    if truncated and STOP in f and _attrs(f[STOP]).get("status") == "complete":
        # a complete run's file is never short: it was cut after the fact (a disk-full abort
        # is short too, but its recorder trimmed `samples` to the rows that reached the disk)
        f.close()
        raise RunFileError(f"{path}: truncated file: {truncated}")
    fmt, version = _plain(f.attrs.get("format")), _plain(f.attrs.get("format_version"))
    if fmt != FORMAT:
        f.close()
        raise RunFileError(f"{path}: format: expected {FORMAT!r}, got {fmt!r}")
    if version not in SUPPORTED_VERSIONS:
        f.close()
        raise RunFileError(f"{path}: format_version: expected one of {list(SUPPORTED_VERSIONS)}, "
                           f"got {version!r}")
    return f


def _status(stop: Mapping[str, Any]) -> tuple[Status, str]:
    status = stop.get("status")
    if status in ("complete", "aborted"):
        return status, str(stop.get("reason", ""))
    return "incomplete", ""


def read_status(path: str | Path) -> str:
    """The end status alone: `complete`, `aborted: <reason>` or `incomplete`."""
    with _open(Path(path)) as f:
        status, reason = _status(_attrs(f[STOP]))
    return f"aborted: {reason}" if status == "aborted" else status


def is_complete(path: str | Path) -> bool:
    """True only for a readable run file whose end status is `complete`."""
    try:
        return read_status(path) == "complete"
    except (RunFileError, KeyError):
        return False


def read_blocks(path: str | Path, columns: Sequence[str]) -> Iterator[tuple[np.ndarray, ...]]:
    """The run file's `columns` (float64, one array each), `BLOCK_ROWS` rows at a time in order:
    at most one block of the file is in memory, whatever the run's length."""
    path = Path(path)
    with _open(path) as f:
        try:
            samples = f[SAMPLES]
            names = tuple(_attrs(samples)["columns"])
        except KeyError as exc:
            raise RunFileError(f"{path}: missing object: {exc}") from None
        index = [_column_index(names, name) for name in columns]
        for row in range(0, samples.shape[0], BLOCK_ROWS):
            block = samples[row:row + BLOCK_ROWS]
            yield tuple(np.ascontiguousarray(block[:, i]) for i in index)


def read_run(path: str | Path) -> Run:
    """Read the whole run file at `path`."""
    path = Path(path)
    with _open(path) as f:
        try:
            samples_ds = f[SAMPLES]
            samples = samples_ds[()]
            sattrs = _attrs(samples_ds)
            stop = _attrs(f[STOP])
            start = _attrs(f[START])
            metadata = _attrs(f[METADATA])
            config = f[CONFIG_YAML][()]
        except KeyError as exc:
            raise RunFileError(f"{path}: missing object: {exc}") from None
        channels = _channels(f, path)
        version = int(_plain(f.attrs["format_version"]))
    status, reason = _status(stop)
    columns = tuple(sattrs["columns"])
    if samples.shape[1:] != (len(columns),):
        raise RunFileError(f"{path}: samples: expected {len(columns)} columns, "
                           f"got shape {samples.shape}")
    config_yaml = _plain(config)
    if not isinstance(config_yaml, str):
        raise RunFileError(f"{path}: config_yaml: expected text, got {type(config_yaml).__name__}")
    return Run(path=path, format_version=version, status=status, reason=reason, columns=columns,
               units=tuple(sattrs["units"]), descriptions=tuple(sattrs["descriptions"]),
               samples=samples, start=start, stop=stop if status != "incomplete" else {},
               metadata=metadata, config_yaml=config_yaml, channels=channels)


def _channels(f: h5py.File, path: Path) -> tuple[Channel, ...]:
    """The file's channel table (`DEFAULT_TABLE` without one), `RunFileError` naming the key."""
    if CHANNELS not in f:
        return DEFAULT_TABLE
    text = _plain(f[CHANNELS][()])
    if not isinstance(text, str):
        raise RunFileError(f"{path}: {CHANNELS}: expected JSON text, got "
                           f"{type(text).__name__}")
    try:
        table = table_from_json(text)
    except ValueError as exc:  # bad JSON, or a channel that is not one (pydantic's errors too)
        raise RunFileError(f"{path}: {CHANNELS}: {_first_line(exc)}") from None
    problems = validate_table(table)
    if problems:
        where, message, value = problems[0]
        key = "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in where)
        raise RunFileError(f"{path}: {CHANNELS}{key}: {message}, got {value!r}")
    return table


def _first_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
