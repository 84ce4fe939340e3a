"""The run file's format, one owner: its name and version, the names of its objects, the stop
record's schema, the metadata of a campaign's run, and the rule that finds a folder's run files.
The writer (`rig.recorder`), the reader (`analysis.dataset`), the campaign (`rig.campaign`), the
fake campaign of the tests (`rig.testing.campaign`), `rig analyze` and `rig view` all take them
from here. Layout and meaning of every object: docs/hdf5-format.md.

    /                  attrs format = "rig.run", format_version = 2
    /start             attrs (start record); config_yaml (dataset), backend_details, metadata,
                       channels (dataset, version 2: the channel table as JSON,
                       `sim.schema.channels.table_json`; version 1 files have none and mean
                       `sim.schema.channels.DEFAULT_TABLE`)
    /samples           rows x channels, float64, attrs columns, units, descriptions, dtypes
    /stop              attrs (stop record, `STOP_FIELDS`), status "running" until the end
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

__all__ = ["ASIDE", "BUS_COUNTS", "CHANNELS", "CONFIG_YAML", "FORMAT", "FORMAT_VERSION",
           "HDF5_LIBVER", "METADATA", "RUNS", "SAMPLES", "START", "STOP", "STOP_FIELDS",
           "SUPPORTED_VERSIONS", "RunFileError", "RunMetadata", "Truth", "run_files"]

FORMAT = "rig.run"
FORMAT_VERSION = 2
"""2: the channel table (`CHANNELS`) and a column per channel; 1: force and displacement only."""
HDF5_LIBVER = ("v110", "v110")
"""HDF5 object formats the run files are written with (h5py `libver`, low and high bound):
those of HDF5 1.10, which SWMR needs and the HDF5 tools of a stable Debian (12: 1.10.8) read;
with "latest" (HDF5 1.14's formats) Debian 12's `h5dump` cannot read a bool attribute."""
SUPPORTED_VERSIONS = (1, 2)
"""Versions the reader reads."""

START, SAMPLES, STOP = "start", "samples", "stop"
CONFIG_YAML, METADATA, BACKEND_DETAILS = "start/config_yaml", "start/metadata", \
    "start/backend_details"
CHANNELS = "start/channels"
"""The channel table (format version 2): a UTF-8 JSON dataset."""
RUNS, ASIDE = "runs", "aside"
"""A campaign folder's run files, and the files of interrupted runs set aside before a rerun."""

BUS_COUNTS = ("cycles", "lost_frames", "wkc_errors", "late_replies", "state_checks",
              "status_errors")
"""What a bus counts in a run (`rig.backends.base.BusStats`, whose fields a test compares), kept
in the stop record as `bus_<count>`."""

STOP_FIELDS: dict[str, tuple[str, object]] = {
    "status": ("S16", "running"),
    "reason": ("S1024", ""),
    "cause": ("S16", ""),  # rig.loop.sinks.Cause: complete, interrupted, limit, backend, ...
    "end_time_unix_s": ("f8", math.nan),
    "end_time_utc": ("S40", ""),
    "cycles": ("i8", -1),
    "rows": ("i8", -1),
    "rows_not_recorded": ("i8", -1),
    "ramp_start_cycle": ("i8", -1),
    "bad_cycles": ("i8", -1),
    "max_consecutive_bad_cycles": ("i8", -1),
    "rows_dropped": ("i8", -1),
    "lateness_cycles": ("i8", -1),
    "lateness_p50_s": ("f8", math.nan),
    "lateness_p99_s": ("f8", math.nan),
    "lateness_max_s": ("f8", math.nan),
    "lateness_tolerance_s": ("f8", math.nan),
    "lateness_within_tolerance": ("f8", math.nan),
    "late_by_period": ("i8", -1),
    "control_max_deviation_db": ("f8", math.nan),
    "control_rms_deviation_db": ("f8", math.nan),
    "loop_sched_fifo_priority": ("i8", -1),
    "loop_cpu": ("i8", -1),
    "loop_thread_notes": ("S512", ""),
    "sink_errors": ("S1024", ""),
    "channel_warnings": ("S1024", ""),  # channels past their warning level (version 2)
    **{f"bus_{name}": ("i8", -1) for name in BUS_COUNTS},  # -1: a backend without a bus
}
"""The stop record: attribute -> (HDF5 dtype, placeholder), created before SWMR writing starts
and overwritten in place at the end (so that it can still be written on a full disk)."""

Truth = Literal["true", "false", "unknown"]


class RunFileError(ValueError):
    """Not a readable run file of a supported format version, a column or a metadata key that is
    not what the format says; the message names the file and the key."""


@dataclass(frozen=True)
class RunMetadata:
    """What a campaign says of one of its runs (`/start/metadata`): the campaign's name, the run's
    id (`safe/L1-1N/rep01`), scenario, level (1-based index, force amplitude Q0 in N), repetition
    (1-based), the plant's seed (-1: not known, a real bus), the friction force for beta (N, NaN:
    not known), the scenario's known damage state, whether the run started from a learned drive
    profile, and the identity of the campaign it belongs to (the campaign folder's manifest's
    `identity`, `rig.manifest.campaign_identity`: name and a digest of the campaign file's text).
    `campaign_identity` is "" in files written before it was recorded: an unknown identity (the
    reader accepts them; `rig analyze` then goes by the campaign's name alone)."""

    campaign: str
    run_id: str
    scenario: str
    level_index: int
    level_n: float
    repetition: int
    seed: int = -1
    friction_force_n: float = math.nan
    damaged: Truth = "unknown"
    feedforward: bool = False
    campaign_identity: str = ""

    def to_attrs(self) -> dict[str, str | int | float | bool]:
        """The HDF5 attributes (str, int, float, bool)."""
        return asdict(self)

    @classmethod
    def from_attrs(cls, attrs: Mapping[str, Any], where: str = "") -> RunMetadata:
        """The metadata of a run file's attributes; `RunFileError` names the first key that is
        missing or of the wrong type (`where`: the file, for the message)."""
        prefix = f"{where}: " if where else ""
        values: dict[str, Any] = {}
        for name, kind in (("campaign", str), ("run_id", str), ("scenario", str),
                           ("level_index", int), ("level_n", float), ("repetition", int),
                           ("seed", int), ("friction_force_n", float), ("damaged", str),
                           ("feedforward", bool), ("campaign_identity", str)):
            if name not in attrs:
                if name in ("campaign", "run_id", "scenario", "level_index", "level_n",
                            "repetition"):
                    raise RunFileError(f"{prefix}metadata.{name}: missing")
                continue
            values[name] = _typed(attrs[name], kind, f"{prefix}metadata.{name}")
        if values.get("damaged", "unknown") not in ("true", "false", "unknown"):
            raise RunFileError(f"{prefix}metadata.damaged: expected 'true', 'false' or "
                               f"'unknown', got {values['damaged']!r}")
        return cls(**values)

    @property
    def truth(self) -> bool | None:
        """The known damage state: True, False, or None when unknown."""
        return {"true": True, "false": False}.get(self.damaged)


def _typed(value: Any, kind: type, key: str) -> Any:
    """`value` as `kind` (an int for a float key, 0/1 for a bool key), else `RunFileError`."""
    if kind is bool and isinstance(value, bool | int) and value in (0, 1, True, False):
        return bool(value)
    if kind is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if kind is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if kind is str and isinstance(value, str):
        return value
    raise RunFileError(f"{key}: expected {kind.__name__}, got {value!r}")


def run_files(root: str | Path, what: str = "data_dir") -> list[Path]:
    """The run files of `root`: the file itself, or every `*.h5` below the folder except those in
    an `aside/` folder (interrupted runs), in path order. A missing `root`, or a folder with no run
    file, is a `RunFileError` naming `what` (the argument that gave `root`) and the path."""
    root = Path(root)
    if root.is_file():
        return [root]
    if not root.is_dir():
        raise RunFileError(f"{what}: expected a run file or a folder of run files, got "
                           f"{str(root)!r} (no such file or folder)")
    files = sorted(p for p in root.rglob("*.h5") if ASIDE not in p.relative_to(root).parts[:-1])
    if not files:
        raise RunFileError(f"{what}: expected run files (*.h5) below {str(root)!r}, found none")
    return files
