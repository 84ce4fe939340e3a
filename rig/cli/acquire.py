"""`rig acquire CAMPAIGN.yaml`: run a campaign, with a progress line and a summary table.

Exit codes: 0 every run complete, 1 an unexpected failure, 2 bad input (nothing started, also a
folder that another `rig acquire` is writing), 3 at least one run aborted or not done (its file is
readable and says why), 130 stopped by Ctrl-C (SIGINT), 143 by SIGTERM, 129 by SIGHUP: the runs
in progress ramped down and say so in their files, the summary is printed, `--resume` continues.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, TextIO

import typer

from rig.cli.common import ClusterOption, MultiValueCommand, fail, input_errors, new_file

if TYPE_CHECKING:
    from rig.campaign import CampaignEvent, Elsewhere, RunSummary
    from rig.config import Campaign
    from rig.loop.signals import StopSignals
    from rig.manifest import PlannedRun
    from rig.run_progress import RunProgress

__all__ = ["acquire"]

EXIT_ABORTED = 3
EXIT_INTERRUPTED = 130   # 128 + SIGINT; SIGTERM and SIGHUP: 128 + theirs (rig.loop.signals)


class Progress:
    """Progress on stderr (or `stream`). On a terminal: one redrawn line with runs done / total,
    the ETA and, per running run, its scenario, level (N and index / `levels_total`), repetition
    (k / `repetitions`), share done, chirp frequency and the control error so far (max |dB|).
    Elsewhere: one line per finished run. Thread-safe: the `RunProgress` events come from another
    thread.
    """

    def __init__(self, levels_total: int, repetitions: int, *, stream: TextIO | None = None,
                 tty: bool | None = None, width: int | None = None) -> None:
        self.levels_total, self.repetitions = levels_total, repetitions
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.width = width or shutil.get_terminal_size((160, 24)).columns - 1
        self.total = 0
        self.done = 0
        self.t0 = time.monotonic()
        self.plan: dict[str, PlannedRun] = {}
        self.running: dict[str, RunProgress | None] = {}   # run_id -> its latest update
        self.line = ""
        self._lock = threading.Lock()

    def __call__(self, event: CampaignEvent) -> None:
        with self._lock:
            self._report(event)

    def _report(self, event: CampaignEvent) -> None:
        from rig.campaign import Planned, RunEnded, RunStarted  # here: `rig --help` stays light

        if isinstance(event, Planned):
            self.total, self.plan = len(event.runs), {r.run_id: r for r in event.runs}
            self._write(f"{self.total} run(s) to do\n")
            return
        if isinstance(event, RunStarted):
            self.running[event.run_id] = None
        elif isinstance(event, RunEnded):
            s = event.summary
            self.done += 1
            self.running.pop(s.run_id, None)
            if not self.tty:
                self._write(f"[{self.done}/{self.total}] {s.run_id}: {s.status} "
                            f"({self._where(s.run_id)}, {s.seconds:.1f} s, control "
                            f"{s.max_error_db:.2f} dB max / {s.rms_error_db:.2f} dB rms)\n")
        else:  # a run's progress
            if event.run_id not in self.running:   # late, after the run's end
                return
            self.running[event.run_id] = event
        if self.tty:
            self.line = self._line()
            self._write("\r" + self.line[:self.width].ljust(self.width))

    def _where(self, run_id: str) -> str:
        """`level 5 N 3/7, repetition 2/15` (the run id alone if it is not in the plan)."""
        run = self.plan.get(run_id)
        if run is None:
            return run_id
        return (f"level {run.level_n:g} N {run.level_index}/{self.levels_total}, "
                f"repetition {run.repetition}/{self.repetitions}")

    def _line(self) -> str:
        """The terminal's line: bar, counts, ETA, then each running run."""
        progress = self.done + sum(u.fraction for u in self.running.values() if u is not None)
        elapsed = time.monotonic() - self.t0
        eta = _duration(elapsed / progress * (self.total - progress)) if progress > 0 else "-"
        width = 20
        filled = round(width * self.done / max(self.total, 1))
        parts = [f"[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} ETA {eta}"]
        for run_id, update in self.running.items():
            run = self.plan.get(run_id)
            name = (f"{run.scenario} {self._where(run_id)}" if run is not None else run_id)
            if update is None:
                parts.append(f"{name} starting")
                continue
            error = ("-" if math.isnan(update.max_error_db)
                     else f"{update.max_error_db:.2f} dB max")
            parts.append(f"{name} {100 * update.fraction:.0f} % ({update.freq_hz:.1f} Hz), "
                         f"control {error}")
        return " | ".join(parts)

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except OSError:   # the terminal is gone (SIGHUP): the rest of the lines are lost
            self.stream = _gone()

    def close(self) -> None:
        with self._lock:
            if self.tty:
                self._write("\n")


def _duration(seconds: float) -> str:
    """`42 s`, `12 min 05 s`, `3 h 07 min`."""
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def _refuse_cluster(campaign_file: Path, campaign: Campaign, address: str,
                    realtime: bool | None, live: bool) -> None:
    """`--cluster` is refused before anything starts where it cannot go: a real rig's runs (or
    an emulated segment's) belong to its PC, a paced run to this host's loop, and the live view
    shows this host's runs (RIG_CLUSTER is not read here)."""
    backend = campaign.spec.rig.backend
    why = None
    if backend == "ethercat":
        why = ("rig.backend: ethercat is a real rig: its runs go on the rig's PC, never on a "
               "cluster" if campaign.spec.rig.emulator is None else
               "rig.emulator: the emulated segment is a veth link of this host: its runs go on "
               "this host")
    elif realtime:
        why = "--realtime: a paced run goes on this host's loop; a cluster runs in virtual time"
    elif live:
        why = "--view/--rrd/--serve: the live view shows this host's runs; pass --no-view"
    if why is not None:
        fail([f"error: --cluster {address}: refused for {campaign_file}: {why}"])


def _check_calibrations(campaign_file: Path, campaign: Campaign, strict: bool) -> None:
    """A channel whose calibration is past due: a warning, or with `strict` exit 2 (before
    anything starts)."""
    import datetime

    from sim.schema.configfile import located

    today = datetime.datetime.now(datetime.UTC).date()
    late = [(i, c) for i, c in enumerate(campaign.spec.channels or [])
            if c.calibration is not None and c.calibration.due < today]
    lines = located(campaign.text, str(campaign_file), [
        (("channels", i, "calibration", "due"),
         f"channel {c.name!r} ({c.sensor.make} {c.sensor.model} #{c.sensor.serial}) was due for "
         f"calibration {(today - c.calibration.due).days} day(s) ago",
         c.calibration.due.isoformat())
        for i, c in late if c.calibration is not None]).problems
    if lines and strict:
        fail([f"error: {line} (--strict)" for line in lines])
    for line in lines:
        typer.echo(f"warning: {line}", err=True)


@contextlib.contextmanager
def _cluster(address: str | None) -> Iterator[Elsewhere | None]:
    """The runs on the Dask cluster of `--cluster` (its client closed at the end), else None:
    this host's processes."""
    if not address:
        yield None
        return
    from rig.campaign_cluster import on_cluster
    from sim.schema.executor import connect

    executor = connect(address)
    try:
        yield on_cluster(executor)
    finally:
        executor.client.close()


def _confirm(yes: bool) -> Callable[[str], bool]:
    """Show a scenario's set-up instruction and wait for the operator (unless --yes)."""
    def confirm(instruction: str) -> bool:
        typer.echo(instruction)
        return yes or typer.confirm("Ready?", default=True)
    return confirm


def acquire(
        campaign_file: Annotated[Path, typer.Argument(
            metavar="CAMPAIGN.yaml", help="The campaign file (e.g. configs/demo.yaml).",
            exists=False, dir_okay=False)],
        out: Annotated[Path | None, typer.Option(
            "--out", help="Campaign folder (default: the file's `output`, or out/<name>).")] = None,
        scenario: Annotated[list[str] | None, typer.Option(
            "--scenario", help="Only this scenario (repeat for several).")] = None,
        levels: Annotated[list[float] | None, typer.Option(
            "--levels", help="Only these levels, N (values of the campaign's levels_n).")] = None,
        repetitions: Annotated[int | None, typer.Option(
            "--repetitions", help="Repetitions per level (default: the campaign's).")] = None,
        resume: Annotated[bool, typer.Option(
            "--resume", help="Continue the campaign in its folder: skip complete runs.")] = False,
        realtime: Annotated[bool | None, typer.Option(
            "--realtime/--virtual", help="Pace the loop in real time, or run the simulated rig "
                                         "as fast as it goes (default: virtual for the "
                                         "simulated rig; EtherCAT is always real time).",
            show_default=False)] = None,
        yes: Annotated[bool, typer.Option(
            "--yes", help="Do not ask the operator to confirm each scenario's set-up.")] = False,
        workers: Annotated[int | None, typer.Option(
            "--workers", help="Worker processes for simulated runs (default: one per core).")
        ] = None,
        view: Annotated[bool | None, typer.Option(
            "--view/--no-view", help="Live view in a rerun viewer (default: on where a viewer "
                                     "can be spawned: a display, not CI).")] = None,
        rrd: Annotated[Path | None, typer.Option(
            "--rrd", help="Save the live recording to this .rrd file (new).", dir_okay=False,
            callback=new_file)] = None,
        serve: Annotated[bool, typer.Option(
            "--serve", help="Serve the live recording over gRPC for a viewer elsewhere.")] = False,
        bind: Annotated[str, typer.Option(
            "--bind", help="IP address to serve on (--serve): loopback by default; one "
                      "other hosts can reach is warned of (no authentication).")] = "127.0.0.1",
        cluster: ClusterOption = None,
        strict: Annotated[bool, typer.Option(
            "--strict", help="Refuse a channel whose calibration is past its due date (default: "
                             "a warning).")] = False,
) -> None:
    """Run a campaign: scenarios x levels x repetitions of a constant-force chirp, into HDF5."""
    from rig.campaign import Selection, run_campaign, select_plan
    from rig.config import load_campaign
    from rig.live.hub import HubOptions, can_spawn_viewer, live_factory
    from rig.loop.signals import StopSignals

    stop = StopSignals()

    with input_errors():
        campaign = load_campaign(campaign_file)
        if cluster:
            _refuse_cluster(campaign_file, campaign, cluster, realtime,
                            bool(view or rrd or serve))
        _check_calibrations(campaign_file, campaign, strict)
        selection = Selection(scenario or None, levels or None, repetitions)
        select_plan(campaign, selection)   # a bad filter: exit 2 before anything is made
        progress = Progress(len(campaign.spec.levels_n),
                            selection.repetitions or campaign.spec.repetitions)
        live = HubOptions(view=not cluster and (can_spawn_viewer() if view is None else view),
                          rrd=rrd, serve=serve, bind=bind)
        try:
            with live_factory(live, campaign.spec.name, campaign.spec.chirp.total_s) as sinks, \
                    _cluster(cluster) as elsewhere:
                summaries = run_campaign(campaign, out=out, selection=selection, resume=resume,
                                         realtime=realtime, confirm=_confirm(yes),
                                         report=progress, workers=workers, sinks=sinks,
                                         stop=stop, elsewhere=elsewhere)
        except KeyboardInterrupt:   # before the campaign caught the signals, or after
            progress.close()
            typer.echo("stopped by Ctrl-C; continue with --resume", err=True)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        progress.close()
    code = _exit_code(summaries, progress.total, stop)
    try:
        _summary_table(summaries)
        typer.echo(f"campaign folder: {out or campaign.output}")
        if code:
            import signal

            by = f" (stopped by {signal.Signals(stop.signum).name})" if stop.is_set() else ""
            done = sum(s.status == "complete" for s in summaries)
            typer.echo(f"{progress.total - done} of {progress.total} run(s) not complete{by}; "
                       "continue with the same command and --resume", err=True)
    except OSError:   # the terminal is gone (SIGHUP): the text is lost, not the exit code
        sys.stdout = sys.stderr = _gone()
    if code:
        raise typer.Exit(code)


def _gone() -> TextIO:
    """Where output goes once the terminal is gone (a write failed: EIO after a hang-up)."""
    import os

    return open(os.devnull, "w", encoding="utf-8")   # open until the process ends


def _exit_code(summaries: list[RunSummary], planned: int, stop: StopSignals) -> int:
    """0 if every planned run is complete; 128 + the stop signal's number if one stopped the
    campaign (or one of its runs alone); else 3 (also when a worker process died: the pool's
    SIGTERM to the others is no operator's stop)."""
    from rig.loop.signals import SIGNAL_OF_CAUSE
    from rig.loop.sinks import Cause

    if stop.is_set():
        return stop.exit_code
    if any(s.cause is Cause.CRASH for s in summaries):
        return EXIT_ABORTED
    signalled = [SIGNAL_OF_CAUSE[s.cause] for s in summaries if s.cause in SIGNAL_OF_CAUSE]
    if signalled:
        return 128 + signalled[0]
    complete = sum(s.status == "complete" for s in summaries)
    return 0 if complete == planned else EXIT_ABORTED


def _summary_table(summaries: list[RunSummary]) -> None:
    if not summaries:
        typer.echo("nothing to do: every selected run is complete")
        return
    typer.echo(f"{'run':<28} {'status':<30} {'wall s':>7} {'max dB':>7} {'rms dB':>7} "
               f"{'p99 late us':>11} {'bad':>5}")
    for s in sorted(summaries, key=lambda s: s.run_id):
        typer.echo(f"{s.run_id:<28} {s.status[:30]:<30} {s.seconds:7.1f} {s.max_error_db:7.2f} "
                   f"{s.rms_error_db:7.2f} {s.lateness_p99_s * 1e6:11.0f} {s.bad_cycles:5d}")
    n_bad = sum(s.status != "complete" for s in summaries)
    typer.echo(f"{len(summaries)} run(s), {len(summaries) - n_bad} complete, {n_bad} aborted")


def register(app: typer.Typer) -> None:
    """Add `acquire` to the `rig` app."""
    app.command("acquire", cls=MultiValueCommand)(acquire)
