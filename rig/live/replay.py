"""Replay of recorded runs into the live view: the live view's `rig.live.stream.Streamer`, fed from
HDF5 files instead of the ring buffer, so a replay has the layout, entity paths and values of the
live run.

    replay(replay_files("out/demo"), target)   # every run of a campaign folder, in path order
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from analysis.dataset import Run, RunFileError, read_run
from rig.live.stream import Streamer
from rig.live.wire import LiveTarget, RunLabel, campaign_facts, live_responses
from rig.stimulus.excitation import ChirpConfig
from sim.schema.configfile import ConfigError, parse_data
from sim.schema.runfile import run_files

__all__ = ["ReplayError", "label_of", "replay", "replay_files"]

BLOCK_ROWS = 1000  # 1 s at 1 kHz: the live FRF and the progress grow as in the live run


class ReplayError(ValueError):
    """The path to replay is neither a run file nor a folder with run files."""


def replay_files(path: str | Path) -> list[Path]:
    """The run files to replay (`sim.schema.runfile.run_files`: a run file itself, or every run
    file of a folder, `aside/` excepted, by path: scenario, level, repetition)."""
    try:
        return run_files(path, "RUN.h5 | CAMPAIGN_DIR")
    except RunFileError as exc:
        raise ReplayError(str(exc)) from None


def label_of(run: Run) -> RunLabel:
    """The run's label from its campaign metadata (a run without one: its file's stem), the
    sweep length from its configuration's `chirp` section (else the run's length), and the
    band, reference and repetitions of its configuration (`campaign_facts`)."""
    try:
        meta = run.run_metadata()
        run_id, level_index, level_n = meta.run_id, meta.level_index, meta.level_n
    except RunFileError:
        run_id, level_index, level_n = run.path.stem, 1, math.nan
    try:
        config = parse_data(run.config_yaml, f"{run.path}: config_yaml") or {}
        chirp = config.get("chirp")
        sweep_s = ChirpConfig.model_validate(chirp).total_s if isinstance(chirp, dict) else None
    except (ConfigError, ValueError, AttributeError):
        config, sweep_s = {}, None
    if sweep_s is None:
        sweep_s = len(run.samples) * run.cycle_s
    return RunLabel(run_id, level_index, level_n, sweep_s, str(run.path),
                    **campaign_facts(config))


def replay(paths: Sequence[Path], target: LiveTarget) -> int:
    """Stream every run file in `paths` to `target` (in order); returns the rows streamed."""
    rows = 0
    for path in paths:
        run = read_run(path)
        responses = live_responses(run.channels)
        view = Streamer(target, label_of(run), responses=responses)
        view.open(run.cycle_s, f"replay of {path} ({run.start.get('backend_kind', '?')} "
                               f"backend, {run.start.get('start_time_utc', '?')})")
        columns = [run.columns.index(c) for c in
                   (*_loop_columns(), *(r.column for r in responses))]
        samples = run.samples[:, columns]
        for start in range(0, len(samples), BLOCK_ROWS):
            view.consume(samples[start:start + BLOCK_ROWS])
        stop = run.stop
        view.close(run.end_status, f"{stop.get('cycles', len(samples))} cycles, "
                                   f"{stop.get('bad_cycles', '?')} bad" if stop else "incomplete")
        rows += view.rows
    return rows


def _loop_columns() -> list[str]:
    """The channels of `rig.loop.channels` in their order (the file may order them differently)."""
    from rig.loop.channels import CHANNELS

    return [c.name for c in CHANNELS]
