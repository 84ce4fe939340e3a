"""The campaign folder: where each run goes, the manifest, and the rules of `--resume`.

Layout (also in docs/campaign-files.md, "The campaign folder")::

    OUT/
      manifest.json              campaign identity, the planned runs, the state of each
      plan.json                  `rig plan`'s prediction (optional; may come before the runs)
      campaign.yaml              the resolved campaign configuration (as run)
      runs/<scenario>/L<i>-<Q0>N/rep<r>.h5    one HDF5 file per run
      feedforward/<scenario>/L<i>-<Q0>N.json  drive profiles learned per level
      aside/                     files of interrupted runs, moved before a rerun (never deleted)
      acquire.lock               the writer lock (`CampaignFolder.lock`): one `rig acquire` at once

The run files are the truth: a run counts as complete only if its file says so. The manifest is an
index written atomically (temporary file + rename) after every run, so a killed campaign leaves it
either old or new, never torn.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import socket
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

from rig.files import named, write_whole
from sim.schema.runfile import ASIDE, RUNS

__all__ = ["ANALYSIS", "RESERVED", "CampaignFolder", "FolderError", "PlannedRun",
           "check_plan_folder", "plan_runs", "read_identity"]

MANIFEST = "manifest.json"
PLAN = "plan.json"   # analysis.planned.PLAN_FILE: a folder holding only it takes its campaign
LOCK = "acquire.lock"
MANIFEST_VERSION = 1
FEEDFORWARD = "feedforward"
ANALYSIS = "analysis"   # rig analyze's report, by default
RESERVED = frozenset({RUNS, FEEDFORWARD, ASIDE, ANALYSIS})
"""The folders of the layout: no scenario is named like one (a scenario is a folder below `runs/`
and `feedforward/`, and run files below any `aside/` folder are left out as set aside)."""


class FolderError(ValueError):
    """The output folder cannot take this campaign (another campaign's, or complete runs without
    --resume); the message says what to do."""


@dataclass(frozen=True)
class PlannedRun:
    """One run of the plan: scenario x level x repetition (1-based level index and repetition)."""

    scenario: str
    level_index: int
    level_n: float
    repetition: int

    @property
    def level_key(self) -> str:
        """Folder name of the level, e.g. `L3-5N`."""
        return f"L{self.level_index}-{self.level_n:g}N"

    @property
    def run_id(self) -> str:
        """Stable identity, e.g. `safe/L3-5N/rep07`."""
        return f"{self.scenario}/{self.level_key}/rep{self.repetition:02d}"


def plan_runs(scenarios: Iterable[str], levels_n: Iterable[float], repetitions: int
              ) -> list[PlannedRun]:
    """Scenarios x levels x repetitions, in acquisition order (scenario, then level, then rep)."""
    levels = list(levels_n)
    return [PlannedRun(s, i + 1, float(q), r) for s in scenarios
            for i, q in enumerate(levels) for r in range(1, repetitions + 1)]


def campaign_identity(name: str, config_yaml: str) -> str:
    """`name:digest`, the digest the first 16 hex digits of the SHA-256 of the campaign file's
    text: the same campaign has the same identity (kept in the manifest and in every run file)."""
    return f"{name}:{hashlib.sha256(config_yaml.encode()).hexdigest()[:16]}"


class CampaignFolder:
    """One campaign's output folder. `is_complete(path)` tells whether a run file is complete (the
    recorder's reader decides; injected so that this module does no HDF5)."""

    def __init__(self, root: str | Path, identity: str,
                 is_complete: Callable[[Path], bool]) -> None:
        self.root = Path(root)
        self.identity = identity
        self._is_complete = is_complete

    @contextlib.contextmanager
    def lock(self) -> Iterator[int]:
        """Hold the folder's writer lock for the block; yields the lock file's descriptor (a
        worker process that holds a copy of it keeps the folder locked until it ends).

        An OS lock (`flock` on `acquire.lock`, made with the folder if need be): the kernel frees
        it when the last process holding it ends, however it ends. The file says who holds it
        (PID, host, start time); it stays after the writer ends. Readers (`rig analyze`) take no
        lock. A folder locked by another writer raises FolderError naming that writer."""
        self.root.mkdir(parents=True, exist_ok=True)
        path = self.root / LOCK
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise FolderError(f"{self.root}: in use by another rig acquire "
                                  f"({_holder(fd)}); wait for it to end, or stop it (Ctrl-C, "
                                  "SIGTERM) and continue with --resume") from None
            holder = json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                 "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                              time.gmtime())}).encode()
            try:
                os.ftruncate(fd, 0)
                os.write(fd, holder)
            except OSError as exc:  # a full disk: the lock holds, the file says nobody
                raise named(path, exc) from exc
            yield fd
        finally:
            os.close(fd)

    def run_path(self, run: PlannedRun) -> Path:
        """Where the run's HDF5 file goes."""
        return self.root / RUNS / run.scenario / run.level_key / f"rep{run.repetition:02d}.h5"

    def feedforward_path(self, run: PlannedRun) -> Path:
        """Where the drive profile learned for the run's scenario and level is kept."""
        return self.root / FEEDFORWARD / run.scenario / f"{run.level_key}.json"

    def complete(self, run: PlannedRun) -> bool:
        """True if the run's file exists and says it is complete."""
        path = self.run_path(run)
        return path.exists() and self._is_complete(path)

    def prepare(self, plan: list[PlannedRun], config_yaml: str, *,
                resume: bool) -> list[PlannedRun]:
        """Check the folder may take this campaign; return the runs still to do (in order).

        A folder of another campaign is refused; a folder of this campaign with complete runs is
        refused unless `resume`. Nothing is deleted or overwritten here.
        """
        manifest = self.root / MANIFEST
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise FolderError(f"{manifest}: unreadable manifest ({exc}); choose another --out"
                                  ) from None
            if old.get("identity") != self.identity:
                raise FolderError(
                    f"{self.root}: holds another campaign ({old.get('identity')!r}, this one is "
                    f"{self.identity!r}); choose another --out")
            done = [r for r in plan if self.complete(r)]
            if done and not resume:
                raise FolderError(f"{self.root}: {len(done)} run(s) of this campaign are complete; "
                                  "pass --resume to continue it, or choose another --out")
        else:
            check_plan_folder(self.root, self.identity.rsplit(":", 1)[0])
        self.root.mkdir(parents=True, exist_ok=True)
        write_whole(self.root / "campaign.yaml", config_yaml)
        todo = [r for r in plan if not self.complete(r)]
        self.write_manifest(plan)
        return todo

    def set_aside(self, run: PlannedRun) -> Path | None:
        """Move an interrupted run's file out of the way before rerunning it (never deleted)."""
        path = self.run_path(run)
        if not path.exists():
            return None
        stamp = time.strftime("%Y%m%dT%H%M%S")
        aside = self.root / ASIDE / f"{run.run_id.replace('/', '_')}.{stamp}.h5"
        aside.parent.mkdir(parents=True, exist_ok=True)
        os.replace(path, aside)
        return aside

    def write_manifest(self, plan: list[PlannedRun]) -> None:
        """Rewrite the manifest atomically with the current state of every planned run."""
        runs = []
        for r in plan:
            path = self.run_path(r)
            state = "complete" if self.complete(r) else ("incomplete" if path.exists() else "todo")
            runs.append({**asdict(r), "run_id": r.run_id, "state": state,
                         "file": str(path.relative_to(self.root))})
        body = {"manifest_version": MANIFEST_VERSION, "identity": self.identity, "runs": runs}
        write_whole(self.root / MANIFEST, json.dumps(body, indent=1))


def _holder(fd: int) -> str:
    """`PID 1234 on host, since 2025-01-31T12:00:00Z`: who holds the lock, as its file says."""
    try:
        who = json.loads(os.pread(fd, 4096, 0))
        return f"PID {who['pid']} on {who['host']}, since {who['started_utc']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "PID unknown: the lock file is being written"


def read_identity(root: Path) -> str | None:
    """The campaign identity in `root`'s manifest; None without a manifest; `FolderError` for a
    manifest that cannot be read or names none."""
    manifest = root / MANIFEST
    if not manifest.is_file():
        return None
    try:
        identity = json.loads(manifest.read_text()).get("identity")
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError) as exc:
        raise FolderError(f"{manifest}: unreadable manifest ({exc})") from None
    if not isinstance(identity, str):
        raise FolderError(f"{manifest}: identity: expected text, got {identity!r}")
    return identity


def check_plan_folder(root: Path, name: str) -> None:
    """Refuse a folder without a manifest for campaign `name` unless it is empty or holds only a
    plan (`PLAN`) of that campaign; a folder with a manifest of another campaign is refused."""
    manifest, plan = root / MANIFEST, root / PLAN
    if manifest.exists():
        try:
            owner = str(json.loads(manifest.read_text()).get("identity")).rsplit(":", 1)[0]
        except (OSError, json.JSONDecodeError, AttributeError) as exc:
            raise FolderError(f"{manifest}: unreadable manifest ({exc}); choose another "
                              "folder") from None
        if owner != name:
            raise FolderError(f"{root}: holds campaign {owner!r}, this one is {name!r}; "
                              "choose another folder")
        return
    if root.exists() and any(p.name not in (PLAN, LOCK) for p in root.iterdir()):
        raise FolderError(f"{root}: not empty and not a campaign folder; choose another --out")
    if plan.exists():
        try:
            owner = json.loads(plan.read_text())["campaign"]["name"]
        except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
            raise FolderError(f"{plan}: unreadable plan ({exc!r}); remove it or choose another "
                              "--out") from None
        if owner != name:
            raise FolderError(f"{root}: holds a plan of campaign {owner!r}, this one is "
                              f"{name!r}; choose another --out")
