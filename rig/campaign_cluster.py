"""A simulated campaign in virtual time on a Dask cluster: `rig acquire --cluster ADDRESS`.

One task per (scenario, level), as on the local worker processes (`rig.campaign`): the worker
runs the group's repetitions in order into a folder of its own (a temporary directory, removed
at the end), each run from the drive profile the ones before it learned, and returns the run
files and the learned profile as bytes. This host writes them into the campaign folder, which
it holds locked: each file is written beside its place and renamed into it, so a file in the
folder is whole. The workers need no shared storage and never see the folder.

A worker lost mid-task has its task re-run by Dask on another worker; nothing of the lost one
reached the folder, and the group starts again from the profile this host holds, so the runs are
those of a local campaign (the same seeds: `rig.campaign.run_seed`). A stop signal (Ctrl-C,
SIGTERM, SIGHUP) cancels the groups not done: the groups already returned are kept, the others
are lost whole (the campaign continues with --resume), no half-run reaches the folder. The live
view shows this host's runs only: it is off here.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass

from analysis.dataset import is_complete
from rig.campaign import Elsewhere, Report, RunEnded, RunStarted, RunSummary, execute_run
from rig.config import Campaign
from rig.files import write_whole
from rig.loop.signals import StopSignals
from rig.loop.sinks import Cause
from rig.manifest import CampaignFolder, PlannedRun
from sim.schema.executor import Executor

__all__ = ["GroupOutcome", "on_cluster", "run_group_detached", "run_on_cluster"]


@dataclass(frozen=True)
class GroupOutcome:
    """What a worker returns for one (scenario, level): a summary per run it ran, each run's file
    (its bytes; None where the run left none), and the learned profile's bytes (None when
    nothing was learned)."""

    runs: list[PlannedRun]
    summaries: list[RunSummary]
    files: list[bytes | None]
    profile: bytes | None


def run_group_detached(campaign: Campaign, identity: str, runs: list[PlannedRun],
                       profile: bytes | None) -> GroupOutcome:
    """Worker: the repetitions `runs` of one (scenario, level) in order, from `profile` (the
    level's learned drive profile, JSON bytes, or None), in a temporary folder; stops at the
    first run that does not complete."""
    with tempfile.TemporaryDirectory(prefix="rig-group-") as tmp:
        folder = CampaignFolder(tmp, identity, is_complete)
        learned = folder.feedforward_path(runs[0])
        if profile is not None:
            learned.parent.mkdir(parents=True, exist_ok=True)
            learned.write_bytes(profile)
        done: list[PlannedRun] = []
        summaries, files = [], []
        for run in runs:
            summary = execute_run(campaign, folder, run, realtime=False)
            done.append(run)
            summaries.append(summary)
            path = folder.run_path(run)
            files.append(path.read_bytes() if path.exists() else None)
            if summary.cause is not Cause.COMPLETE:
                break
        return GroupOutcome(done, summaries, files,
                            learned.read_bytes() if learned.exists() else None)


def run_on_cluster(campaign: Campaign, folder: CampaignFolder, todo: list[PlannedRun],
                   report: Report, stop: StopSignals, executor: Executor) -> list[RunSummary]:
    """The groups of `todo` as tasks of `executor`; each returned group is written into `folder`
    as it arrives and reported (`RunStarted`, `RunEnded` per run); `stop` cancels the rest."""
    groups: dict[tuple[str, int], list[PlannedRun]] = {}
    for run in todo:
        groups.setdefault((run.scenario, run.level_index), []).append(run)
    tasks = [(campaign, folder.identity, runs, _profile(folder, runs[0]))
             for runs in groups.values()]
    summaries: list[RunSummary] = []
    for _, outcome in executor.completed(run_group_detached, tasks, stop.is_set):
        _write(folder, outcome)
        for summary in outcome.summaries:
            report(RunStarted(summary.run_id))
            summaries.append(summary)
            report(RunEnded(summary))
    return summaries


def on_cluster(executor: Executor) -> Elsewhere:
    """`run_campaign`'s `elsewhere`: the runs as tasks of `executor` (`run_on_cluster`)."""
    def run(campaign: Campaign, folder: CampaignFolder, todo: list[PlannedRun], report: Report,
            stop: StopSignals) -> list[RunSummary]:
        return run_on_cluster(campaign, folder, todo, report, stop, executor)
    return run


def _profile(folder: CampaignFolder, run: PlannedRun) -> bytes | None:
    """The level's learned profile in the campaign folder (from an earlier part of it)."""
    path = folder.feedforward_path(run)
    return path.read_bytes() if path.exists() else None


def _write(folder: CampaignFolder, outcome: GroupOutcome) -> None:
    """The group's run files (an interrupted file of the run set aside first) and its profile."""
    for run, data in zip(outcome.runs, outcome.files, strict=True):
        if data is not None:
            folder.set_aside(run)
            write_whole(folder.run_path(run), data)
    if outcome.profile is not None and outcome.runs:
        write_whole(folder.feedforward_path(outcome.runs[0]), outcome.profile)


