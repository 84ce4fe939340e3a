"""`rig acquire CAMPAIGN.yaml`: run a campaign, with a progress line and a summary table.

Exit codes: 0 every run complete, 1 an unexpected failure, 2 bad input (nothing started),
3 at least one run aborted (its file is readable and says why), 130 stopped by Ctrl-C.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, cast

import typer

from rig.cli_common import MultiValueCommand, input_errors

if TYPE_CHECKING:
    from rig.campaign import RunSummary

__all__ = ["acquire"]

EXIT_ABORTED = 3
EXIT_INTERRUPTED = 130


class Progress:
    """Progress on stderr: a line per run (one redrawn line on a terminal), ETA from runs done."""

    def __init__(self) -> None:
        self.total = 0
        self.done = 0
        self.t0 = time.monotonic()
        self.tty = sys.stderr.isatty()
        self.running: list[str] = []
        self.last_error = ""

    def __call__(self, kind: str, payload: object) -> None:
        if kind == "plan":
            self.total = len(cast("list[object]", payload))
            typer.echo(f"{self.total} run(s) to do", err=True)
            return
        if kind == "start":
            self.running.append(str(payload))
        else:
            s = cast("RunSummary", payload)
            self.done += 1
            self.running = [r for r in self.running if r != s.run_id]
            self.last_error = f"control {s.max_error_db:.2f} dB max / {s.rms_error_db:.2f} dB rms"
            if not self.tty:
                typer.echo(f"[{self.done}/{self.total}] {s.run_id}: {s.status} "
                           f"({s.seconds:.1f} s, {self.last_error})", err=True)
        if self.tty:
            elapsed = time.monotonic() - self.t0
            eta = elapsed / self.done * (self.total - self.done) if self.done else float("nan")
            width = 24
            filled = round(width * self.done / max(self.total, 1))
            line = (f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
                    f"ETA {eta:5.0f} s  now: {', '.join(self.running) or '-'}  {self.last_error}")
            sys.stderr.write(line[:160].ljust(160))
            sys.stderr.flush()

    def close(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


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
        realtime: Annotated[bool, typer.Option(
            "--realtime/--virtual", help="Pace the loop in real time (always with hardware) or "
                                         "run the simulated rig as fast as it goes.")] = False,
        yes: Annotated[bool, typer.Option(
            "--yes", help="Do not ask the operator to confirm each scenario's set-up.")] = False,
        workers: Annotated[int | None, typer.Option(
            "--workers", help="Worker processes for simulated runs (default: one per core).")
        ] = None,
        view: Annotated[bool | None, typer.Option(
            "--view/--no-view", help="Live view in a rerun viewer (default: on where a viewer "
                                     "can be spawned: a display, not CI).")] = None,
        rrd: Annotated[Path | None, typer.Option(
            "--rrd", help="Save the live recording to this .rrd file (new).", dir_okay=False)
        ] = None,
        serve: Annotated[bool, typer.Option(
            "--serve", help="Serve the live recording over gRPC for a viewer elsewhere.")] = False,
        bind: Annotated[str, typer.Option(
            "--bind", help="Address to serve on (--serve); loopback by default.")] = "127.0.0.1",
) -> None:
    """Run a campaign: scenarios x levels x repetitions of a constant-force chirp, into HDF5."""
    from rig.campaign import Selection, run_campaign
    from rig.config import load_campaign
    from rig.live_hub import HubOptions, can_spawn_viewer, live_factory

    with input_errors():
        campaign = load_campaign(campaign_file)
        selection = Selection(scenario or None, levels or None, repetitions)
        progress = Progress()
        live = HubOptions(view=can_spawn_viewer() if view is None else view, rrd=rrd,
                          serve=serve, bind=bind)
        try:
            with live_factory(live, campaign.spec.name, campaign.spec.chirp.total_s) as sinks:
                summaries = run_campaign(campaign, out=out, selection=selection, resume=resume,
                                         realtime=realtime, confirm=_confirm(yes),
                                         report=progress, workers=workers, sinks=sinks)
        except KeyboardInterrupt:
            progress.close()
            typer.echo("stopped by Ctrl-C; the interrupted run is recorded as aborted; "
                       "continue with --resume", err=True)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        progress.close()
    _summary_table(summaries)
    folder = out or campaign.output
    typer.echo(f"campaign folder: {folder}")
    if any("interrupt" in s.status for s in summaries):
        raise typer.Exit(EXIT_INTERRUPTED)
    if any(s.status != "complete" for s in summaries):
        raise typer.Exit(EXIT_ABORTED)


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
