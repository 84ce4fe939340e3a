"""Running a campaign: scenarios x levels x repetitions, one `run_once` per run.

The repetitions of one (scenario, level) run in order, because each can start from the drive profile
learned by the ones before (kept in the campaign folder). Different (scenario, level) groups are
independent: with the simulated rig in virtual time they run on worker processes, one per core.
With real hardware everything runs in this process, in order, and the operator is asked to set the
structure up before each scenario; over the emulated segment that `rig.emulator` starts per run
(`rig.backends.emulated`) nobody is asked: each run's emulator takes its scenario and seed.

Stop signals (Ctrl-C, SIGTERM, SIGHUP: `rig.loop.signals`): every run in progress ramps its drive
to zero and is recorded as aborted (`interrupted` / `terminated`); no other run starts. The
worker processes end with the campaign's process, however it ends (SIGKILL included): the
kernel sends them SIGTERM (PR_SET_PDEATHSIG), their runs stop in order, and they exit. The
campaign folder is locked while the campaign runs, worker processes included
(`CampaignFolder.lock`).

Progress: `report(event)` gets typed events: `Planned` (the runs to do), `RunStarted`,
`RunEnded` (its `RunSummary`) and `RunProgress`. Every run feeds a lossy
`rig.run_progress.ProgressSink`, whose updates reach `report` through a bounded queue and a relay
thread (`rig.run_progress`): a `report` that blocks on them never holds up a run.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import os
import queue
import signal
import threading
import time
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from analysis.dataset import is_complete, read_blocks
from rig.backends.base import Backend
from rig.config import Campaign, RigSection
from rig.loop.channels import extra_channels
from rig.loop.cycle import Stop, run_once
from rig.loop.signals import StopSignals, catching, install
from rig.loop.sinks import Cause, Sink
from rig.loop.timing import loop_cpu
from rig.manifest import CampaignFolder, PlannedRun, campaign_identity, plan_runs
from rig.recorder import Recorder
from rig.run_progress import QUEUE_SIZE, ProgressSink, Relay, RunProgress, post_to
from rig.stimulus.control import DriveProfile
from rig.stimulus.excitation import Excitation
from rig.stimulus.learning import LEARN_COLUMNS, learn_from_blocks
from sim.schema.channels import table_json
from sim.schema.lifetime import end_with_parent
from sim.schema.runfile import RunMetadata, Truth

__all__ = ["CampaignEvent", "Elsewhere", "PacingError", "Planned", "Report", "RunEnded",
           "RunStarted", "RunSummary", "Selection", "SelectionError", "paced", "run_campaign"]


class PacingError(ValueError):
    """`--virtual` asked of a rig that runs in real time only."""


class SelectionError(ValueError):
    """`--scenario`, `--levels` or `--repetitions` names nothing the campaign has."""


def paced(campaign: Campaign, realtime: bool | None) -> bool:
    """Whether the loop is paced in real time: `realtime` as asked, and by default (None) real
    time with the EtherCAT backend, virtual time with the simulated plant.

    The EtherCAT backend is always paced: a structure on the bus, real or emulated, moves in real
    time, and an unpaced loop would send frames back to back (the drive's samples no longer 1 ms
    apart, the process-data watchdog and the receive timeout meaningless)."""
    backend = campaign.spec.rig.backend
    if backend != "sim" and realtime is False:
        raise PacingError(f"--virtual: the {backend} backend runs in real time only (its "
                          f"structure, real or emulated, moves in real time); drop --virtual")
    return backend != "sim" if realtime is None else realtime


@dataclass(frozen=True)
class Selection:
    """Which part of the campaign to run (the CLI's filters); None means all."""

    scenarios: Sequence[str] | None = None
    levels_n: Sequence[float] | None = None
    repetitions: int | None = None


@dataclass(frozen=True)
class RunSummary:
    """What the operator sees of one finished run."""

    run_id: str
    status: str               # "complete" | "aborted: reason"
    cause: Cause              # why it ended: what exit codes and the next run are decided from
    seconds: float            # wall time of the run
    max_error_db: float       # control quality over the analysis band
    rms_error_db: float
    lateness_p99_s: float
    bad_cycles: int


@dataclass(frozen=True)
class Planned:
    """The runs the campaign will do, in order (before the first starts)."""

    runs: list[PlannedRun]


@dataclass(frozen=True)
class RunStarted:
    """A run has started."""

    run_id: str


@dataclass(frozen=True)
class RunEnded:
    """A run has ended."""

    summary: RunSummary


CampaignEvent = Planned | RunStarted | RunEnded | RunProgress
Report = Callable[[CampaignEvent], None]
"""What `run_campaign` tells of its progress."""


def select_plan(campaign: Campaign, selection: Selection) -> list[PlannedRun]:
    """The planned runs after the CLI's filters; a filter naming nothing known is a
    `SelectionError` naming the values and the campaign's choices."""
    spec = campaign.spec
    names = [s.name for s in spec.scenarios]
    scenarios = list(selection.scenarios or names)
    unknown = [s for s in scenarios if s not in names]
    if unknown:
        raise SelectionError(f"--scenario: expected scenarios of the campaign "
                             f"({', '.join(names)}), got {', '.join(unknown)}")
    levels = list(spec.levels_n)
    chosen = [float(q) for q in (selection.levels_n or levels)]
    missing = [q for q in chosen if q not in levels]
    if missing:
        raise SelectionError(f"--levels: expected levels of the campaign "
                             f"({', '.join(f'{q:g}' for q in levels)} N), got "
                             f"{', '.join(f'{q:g}' for q in missing)}")
    reps = spec.repetitions if selection.repetitions is None else selection.repetitions
    if reps < 1:
        raise SelectionError(f"--repetitions: expected >= 1, got {reps}")
    return [r for r in plan_runs(names, levels, reps)
            if r.scenario in scenarios and r.level_n in chosen]


def run_seed(base_seed: int, run: PlannedRun) -> int:
    """A reproducible seed per run: the same campaign seed and run give the same noise."""
    return (base_seed * 1_000_003 + zlib.crc32(run.run_id.encode())) % 2**32


def make_backend(campaign: Campaign, run: PlannedRun) -> tuple[Backend, float]:
    """The backend of `campaign.rig` for `run` (a fresh plant or bus session per run) and its
    cycle period (s), known from its configuration before it is opened."""
    rig = campaign.spec.rig
    if rig.backend == "sim":
        from rig.backends.sim import SimBackend

        plant = campaign.plant
        assert plant is not None
        return (SimBackend(plant, run.scenario, run_seed(rig.seed, run), campaign.channels),
                plant.cycle_s)
    from rig.backends.ethercat import EthercatBackend

    bus = campaign.bus
    assert bus is not None and campaign.bus_path is not None
    extra = extra_channels(campaign.channels)  # inputs of the bus file (rig.config checks)
    master = EthercatBackend(bus, interface=rig.interface, responses=[c.input for c in extra])
    if rig.emulator is None:
        return master, bus.cycle_s
    from rig.backends.emulated import EmulatedBus

    e = rig.emulator   # the emulated segment, started per run (rig.backends.emulated)
    args = ["--plant", str(campaign.emulator_plant_path), "--scenario", run.scenario,
            "--seed", str(run_seed(rig.seed, run))]
    if e.realtime_priority is not None:
        args += ["--realtime", str(e.realtime_priority)]
    if extra:  # what the emulated terminals' other inputs measure
        args += ["--channels", table_json(extra)]
    return EmulatedBus(master, e.interface, campaign.bus_path, args), bus.cycle_s


Elsewhere = Callable[[Campaign, CampaignFolder, list[PlannedRun], "Report", StopSignals],
                    list["RunSummary"]]
"""Runs a campaign's runs (given its folder, the runs to do, the report and the stop signals)
somewhere else than this host's processes; returns a summary per run done."""

SinkFactory = Callable[[PlannedRun, Path], Sequence[Sink]]
"""Builds the extra (lossy) sinks of a run (given the run and its file), e.g. the live view; must
pickle (worker processes)."""


def execute_run(campaign: Campaign, folder: CampaignFolder, run: PlannedRun, *,
                realtime: bool, sinks: SinkFactory | None = None,
                progress: Callable[[RunProgress], None] | None = None,
                stop: Stop | None = None) -> RunSummary:
    """One run: backend, excitation (with the level's learned profile), recorder, extra sinks,
    loop; then the control quality and the updated profile. `progress` (non-blocking) gets the
    run's `RunProgress` a few times a second; `stop` is polled every cycle (`run_once`)."""
    spec = campaign.spec
    folder.set_aside(run)
    profile_path = folder.feedforward_path(run)
    learning = spec.control.learning.enabled
    profile = DriveProfile.load(profile_path) if learning and profile_path.exists() else None
    backend, cycle_s = make_backend(campaign, run)
    excitation = Excitation(spec.chirp, spec.control, run.level_n, cycle_s, feedforward=profile)
    path = folder.run_path(run)
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = RunMetadata(
        campaign=spec.name, run_id=run.run_id, scenario=run.scenario,
        level_index=run.level_index, level_n=run.level_n, repetition=run.repetition,
        seed=run_seed(spec.rig.seed, run) if _seeded(spec.rig) else -1,
        friction_force_n=spec.friction_force_n or float("nan"),
        damaged=_truth(campaign, run.scenario), feedforward=profile is not None,
        campaign_identity=folder.identity)
    recorder = Recorder(path, config_yaml=campaign.resolved_yaml(), metadata=metadata.to_attrs(),
                        expected_rows=math.ceil((spec.chirp.total_s + spec.ramp_s) / cycle_s))
    extra = list(sinks(run, path)) if sinks else []
    if progress is not None:
        extra.append(ProgressSink(run.run_id, excitation, progress))
    t0 = time.monotonic()
    result = run_once(backend, excitation, recorder, limits=spec.limits, realtime=realtime,
                      ramp_s=spec.ramp_s, stop=stop, sinks=extra, table=campaign.channels)
    seconds = time.monotonic() - t0
    if result.status == "complete" and learning:
        profile_path.parent.mkdir(parents=True, exist_ok=True)   # the file read in blocks:
        learn_from_blocks(lambda: read_blocks(path, LEARN_COLUMNS), previous=profile,
                          settings=spec.control.learning).save(profile_path)
    quality = result.control_quality_db or (float("nan"), float("nan"))
    return RunSummary(run.run_id, result.end_status, result.cause, seconds, quality[0],
                      quality[1], result.lateness.p99_s, result.bad_cycles)


def _seeded(rig: RigSection) -> bool:
    """Whether the run's plant takes the run's seed: in process, or in the emulator `rig acquire`
    starts; a bus the campaign does not start (real, or an emulator started by hand) is -1."""
    return rig.backend == "sim" or rig.emulator is not None


def _truth(campaign: Campaign, scenario: str) -> Truth:
    """The scenario's known damage state, for analysis."""
    s = next(s for s in campaign.spec.scenarios if s.name == scenario)
    return "unknown" if s.damaged is None else "true" if s.damaged else "false"


# -- worker processes (virtual time, simulated rig) ------------------------------------------------

_events: Any = None
_no_more: Any = None      # set: no further run starts (the campaign stops)
_post: Callable[[RunProgress], None] | None = None
_stop = StopSignals()     # stops this worker's run: its own signal, the campaign's, its parent's
_busy = threading.Lock()  # held while a run goes (and writes into the folder)
_held: Any = None         # the folder lock's descriptor, open until this process ends
_WATCH_S = 0.1
"""How often a worker looks for the campaign's stop and its parent's end, s."""


class _HeldLock:
    """The folder lock's descriptor (`CampaignFolder.lock`), sent to a worker process as it
    starts: a copy of the descriptor, so that the folder stays locked until the last process of
    the campaign has ended, also when the campaign's process is killed before its workers."""

    def __init__(self, fd: int) -> None:
        self.fd = fd

    def __reduce__(self) -> tuple[Any, ...]:
        from multiprocessing.reduction import DupFd  # only while a process is being spawned

        return _received_lock, (DupFd(self.fd),)


def _received_lock(dup: Any) -> _HeldLock:
    return _HeldLock(dup.detach())


def _init_worker(events: Any, no_more: Any, signum: Any, updates: Any, parent: int,
                 held: _HeldLock) -> None:
    """Worker: the queues, the stop signals caught (`_stop`), SIGTERM when the campaign's process
    ends (however it ends) and the thread that watches both."""
    global _events, _no_more, _post, _held
    _events, _no_more, _post, _held = events, no_more, post_to(updates), held
    install(_stop.set)
    end_with_parent(parent)
    threading.Thread(target=_watch, args=(signum, parent), name="rig-worker-watch",
                     daemon=True).start()


def _watch(signum: Any, parent: int) -> None:
    """Worker: stop the run when the campaign stops (`signum` set: its signal), and end this
    process once its parent has ended (PR_SET_PDEATHSIG's SIGTERM has stopped the run: it ends
    in order, then nothing is left to wait for)."""
    while True:
        time.sleep(_WATCH_S)
        if signum.value:
            _stop.set(signum.value)
        if os.getppid() != parent:
            _stop.set(signal.SIGTERM)
            with _busy:
                os._exit(128 + signal.SIGTERM)


def _run_group(session: _Session, runs: list[PlannedRun]) -> int:
    """Worker: the repetitions of one (scenario, level) in order; stops at an abort or a stop.
    `session` comes pickled from the campaign's process: the campaign as resolved there, never
    its file read again (an edit of the file during the campaign changes nothing). Returns how
    many `RunEnded` events it put (the parent waits for that many: a queue's last items can
    still be on their way when the worker's task is done)."""
    campaign, folder, sinks = session.campaign, session.folder, session.sinks
    ended = 0
    for run in runs:
        with _busy:
            if _stop.is_set() or _no_more.is_set():
                return ended
            _events.put(RunStarted(run.run_id))
            summary = execute_run(campaign, folder, run, realtime=False, sinks=sinks,
                                  progress=_post, stop=_stop)
            _events.put(RunEnded(summary))
        ended += 1
        if summary.cause is not Cause.COMPLETE:
            if summary.cause in SIGNALLED:
                _no_more.set()   # this worker was signalled alone: the campaign stops too
            return ended
    return ended


SIGNALLED = frozenset({Cause.INTERRUPTED, Cause.TERMINATED})
"""The causes of a run stopped by a signal: the campaign stops."""


def run_campaign(campaign: Campaign, *, out: Path | None, selection: Selection, resume: bool,
                 realtime: bool | None, confirm: Callable[[str], bool], report: Report,
                 workers: int | None = None, sinks: SinkFactory | None = None,
                 stop: StopSignals | None = None,
                 elsewhere: Elsewhere | None = None) -> list[RunSummary]:
    """Run the selected part of `campaign` into its folder; returns one summary per finished run.

    `confirm(instruction)` asks the operator to set a scenario up (real hardware only; False stops);
    `report(event)` receives `Planned`, `RunStarted` and `RunEnded` on this thread, and
    `RunProgress` a few times a second per running run on another one (so it must be
    thread-safe). `sinks` adds lossy sinks to every
    run (the live view). `realtime`: see `paced` (None: the backend's default).

    Called from the main thread, it catches the stop signals into `stop` (new if None): every
    running run stops in order and no other starts (the summaries then fall short of the plan;
    `stop.signum` says which signal came). The folder is locked for the campaign
    (`CampaignFolder.lock`: FolderError if another writer holds it). `elsewhere` (simulated
    rig in virtual time only): runs the runs instead of this host's processes, without `sinks`
    (`rig.campaign_cluster.on_cluster`: a Dask cluster's workers).
    """
    from rig.backends.emulated import emulated_link

    pace = paced(campaign, realtime)  # before anything starts
    if elsewhere is not None and (campaign.spec.rig.backend != "sim" or pace):
        raise PacingError("a cluster takes simulated runs in virtual time only, got "
                          f"rig.backend {campaign.spec.rig.backend}"
                          f"{' in real time' if pace else ''}")
    chosen = set(select_plan(campaign, selection))   # before anything is made
    if pace:
        loop_cpu()  # RIG_LOOP_CPU checked here, not at the first run
    stop = stop or StopSignals()
    # rig.emulator: checked, the veth pair up, removed at the end
    with catching(stop.set), emulated_link(campaign), contextlib.ExitStack() as stack:
        root = out or campaign.output
        folder = CampaignFolder(root, campaign_identity(campaign.spec.name, campaign.text),
                                is_complete)
        lock = stack.enter_context(folder.lock())
        plan = plan_runs([s.name for s in campaign.spec.scenarios], campaign.spec.levels_n,
                         max(campaign.spec.repetitions, selection.repetitions or 0))
        todo = [r for r in folder.prepare(plan, campaign.resolved_yaml(), resume=resume)
                if r in chosen]
        report(Planned(todo))
        session = _Session(campaign, folder, pace, sinks)
        n = workers or os.cpu_count() or 1
        if elsewhere is not None:
            summaries = elsewhere(campaign, folder, todo, report, stop)
        elif campaign.spec.rig.backend == "sim" and not pace and n > 1 and len(todo) > 1:
            summaries = _run_parallel(session, todo, report, n, stop, lock)
        else:
            updates: queue.Queue[RunProgress] = queue.Queue(QUEUE_SIZE)
            with contextlib.closing(Relay(updates, report)):
                summaries = _run_serial(session, todo, confirm, report, post_to(updates), stop)
        folder.write_manifest(plan)
        return summaries


@dataclass(frozen=True)
class _Session:
    """What every run of one `run_campaign` shares (pickled to the worker processes): the
    campaign as resolved once, its folder, the pacing, the extra sinks."""

    campaign: Campaign
    folder: CampaignFolder
    realtime: bool
    sinks: SinkFactory | None


def _run_serial(session: _Session, todo: list[PlannedRun], confirm: Callable[[str], bool],
                report: Report, progress: Callable[[RunProgress], None], stop: StopSignals
                ) -> list[RunSummary]:
    campaign, folder = session.campaign, session.folder
    summaries: list[RunSummary] = []
    scenario = None
    # no operator to ask and no structure to let settle: simulated, or emulated per run
    unattended = campaign.spec.rig.backend == "sim" or campaign.spec.rig.emulator is not None
    for run in todo:
        if run.scenario != scenario and not unattended and not stop.is_set():
            spec = next(s for s in campaign.spec.scenarios if s.name == run.scenario)
            if not _ready(confirm, spec.instruction
                          or f"Set the structure up for '{run.scenario}'.", stop):
                break
        if summaries and not unattended and not stop.is_set():
            time.sleep(campaign.spec.settle_s)   # the structure comes to rest between runs
        if stop.is_set():
            break
        scenario = run.scenario
        report(RunStarted(run.run_id))
        summary = execute_run(campaign, folder, run, realtime=session.realtime,
                              sinks=session.sinks, progress=progress, stop=stop)
        summaries.append(summary)
        report(RunEnded(summary))
    return summaries


def _ready(confirm: Callable[[str], bool], instruction: str, stop: StopSignals) -> bool:
    """The operator's answer to `instruction`; a stop signal while asked is recorded in `stop`
    and answers False at once (no run goes, so nothing is to ramp down)."""
    def interrupt(signum: int) -> None:
        stop.set(signum)
        raise KeyboardInterrupt

    try:
        with catching(interrupt):
            return confirm(instruction)
    except BaseException:   # KeyboardInterrupt, or what the prompt made of it
        if stop.is_set():
            return False
        raise


def _run_parallel(session: _Session, todo: list[PlannedRun], report: Report, workers: int,
                  stop: StopSignals, lock: int) -> list[RunSummary]:
    """The groups of `todo` on worker processes; a stop signal is passed on to their runs."""
    groups: dict[tuple[str, int], list[PlannedRun]] = {}
    for run in todo:
        groups.setdefault((run.scenario, run.level_index), []).append(run)
    ctx = mp.get_context("spawn")
    events, no_more, updates = ctx.Queue(), ctx.Event(), ctx.Queue(QUEUE_SIZE)
    signum = ctx.RawValue("i", 0)   # the campaign's stop signal, for the workers' runs
    summaries: list[RunSummary] = []
    started: list[str] = []         # the runs whose start the workers reported
    with contextlib.closing(Relay(updates, report)), ProcessPoolExecutor(
            min(workers, len(groups)), mp_context=ctx, initializer=_init_worker,
            initargs=(events, no_more, signum, updates, os.getpid(), _HeldLock(lock))) as pool:
        futures = [pool.submit(_run_group, session, runs) for runs in groups.values()]
        pending = set(futures)
        while pending:
            _drain(events, report, summaries, timeout=0.2, started=started)
            if stop.is_set() and not signum.value:
                signum.value = stop.signum   # the workers' runs ramp down; no new run starts
                no_more.set()
            pending = {f for f in pending if not f.done()}
        # every run's end, also those still in the queue's pipe when their worker finished
        want = sum(f.result() for f in futures if f.exception() is None)
        deadline = time.monotonic() + _DRAIN_S
        while len(summaries) < want and time.monotonic() < deadline:
            _drain(events, report, summaries, timeout=0.1, started=started)
        _drain(events, report, summaries, timeout=0.0, started=started)
        crashed = False
        for f in futures:
            exc = f.exception()
            # a worker that a stop signal (Ctrl-C to the terminal's group) reached as it started
            stopped = stop.is_set() and isinstance(exc, KeyboardInterrupt | BrokenProcessPool)
            crashed |= isinstance(exc, BrokenProcessPool) and not stopped
            if exc is not None and not stopped and not isinstance(exc, BrokenProcessPool):
                raise exc   # a worker's failure is the campaign's
    if crashed:  # the pool ended every worker: the runs going then end here, not done
        ended = {s.run_id for s in summaries}
        for run_id in (r for r in started if r not in ended):
            summary = RunSummary(run_id, f"aborted: {WORKER_DIED}", Cause.CRASH, math.nan,
                                 math.nan, math.nan, math.nan, 0)
            summaries.append(summary)
            report(RunEnded(summary))
    return summaries


WORKER_DIED = ("its worker process died (killed by a signal, or a crash in a C library such "
               "as HDF5's); the campaign's workers were ended with it, --resume redoes the runs "
               "not done (an unfinished file is set aside)")
"""The status of the runs that were going when a worker process died."""


_DRAIN_S = 10.0
"""How long the campaign waits for finished workers' last events, s."""


def _drain(events: Any, report: Report, summaries: list[RunSummary], timeout: float,
           started: list[str]) -> None:
    try:
        while True:
            event = events.get(timeout=timeout)
            if isinstance(event, RunEnded):
                summaries.append(event.summary)
            elif isinstance(event, RunStarted):
                started.append(event.run_id)
            report(event)
            timeout = 0.0
    except queue.Empty:
        return
