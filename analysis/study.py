"""The analysis of a campaign: runs -> FRF per scenario and level -> z-test against the reference.

    data = scan_campaign("out/paper", RunSettings())
    result = analyze(data, StudyOptions(reference="safe"))
    result.decisions, result.detections, result.levels["bolt"][5.0], result.partial
    result.channel_levels["accel_tip"]["bolt"][5.0]    # any response channel's

Steps (each problem becomes a `Problem` naming the file and run, and the rest goes on):
1. Checks across runs: run_ids are unique, and every used run must share the reference scenario's
   sample rate, FRF grid (resolution and excited band), analysis band and response channels;
   others are left out.
2. Per response channel, scenario and level: `analysis.damage.combine_repetitions` (mean, spread,
   coherence); a level with fewer than 2 usable runs has no spread and is reported.
3. Per response channel and other scenario and level: `detect` against the reference at the same
   level (Eq. 28 and Eq. 27), beta = friction force / Q0 where the force is known
   (`friction_force_n`, else the runs'), each channel at the per-channel confidence of the
   correction (`analysis.decision`: Šidák, c^(1/m) for m channels); per scenario and level one
   `Decision`: detected when any channel is.
4. Per reference level with >= 4 runs: `false_alarm_split` per channel and its decision (a
   detection there is a false alarm); where every scenario's truth is known (`damaged`
   metadata), the confusion table of the decisions.
5. Per response channel, scenario and level: `analysis.modes.level_modes`, each resonance in the
   band with its frequency and damping ratio and their spread over the repetitions
   (`StudyResult.modes`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from importlib.metadata import version as package_version
from pathlib import Path
from typing import TypeVar

import numpy as np

from analysis.campaign_data import CampaignData, RunRecord
from analysis.damage import (
    DamageError,
    Detection,
    LevelFrf,
    SigmaMode,
    SpreadKind,
    combine_repetitions,
    confusion,
    detect,
    false_alarm_split,
    z_threshold,
)
from analysis.decision import Correction, Decision, decide, per_channel_confidence
from analysis.defaults import DEFAULT_BAND_HZ, DEFAULT_CONFIDENCE, DEFAULT_REFERENCE
from analysis.modes import LevelMode, level_modes
from analysis.responses import primary
from sim.schema.channels import Channel

__all__ = ["Problem", "StudyOptions", "StudyResult", "analyze"]

T = TypeVar("T")


@dataclass(frozen=True)
class StudyOptions:
    """Choices of the analysis; None means: from the runs' configuration, else the default.

    reference: the intact scenario; confidence: of the z-test (default `DEFAULT_CONFIDENCE`,
    z = 3); spread, sigma: the readings of |X_S - X_D| and sigma_S (`analysis.damage`);
    friction_force_n (N): overrides the runs' own for beta; split: how the reference runs are
    halved for the false-alarm test; correction: of the per-channel confidence across the
    response channels ("sidak", or "none": each channel at the confidence, `analysis.decision`).
    """

    reference: str | None = None
    confidence: float | None = None
    spread: SpreadKind = "magnitude"
    sigma: SigmaMode = "per_frequency"
    friction_force_n: float | None = None
    split: str = "interleaved"
    correction: Correction = "sidak"


@dataclass(frozen=True)
class Problem:
    """Something that makes the result partial: `where` names the file(s) and run(s)."""

    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.where}: {self.message}"


@dataclass(frozen=True)
class StudyResult:
    """What `rig analyze` reports. responses: the response channels analysed; channel_levels:
    response -> scenario -> level_n (N) -> LevelFrf (`levels`: the primary response's); band_hz
    (Hz); detections and false_alarm_tests: one per response channel, scenario and level, each
    at `per_channel_threshold`; decisions and false_alarm_decisions: one per scenario and level
    across the channels; modes: per response, scenario and level, each resonance fitted
    (`analysis.modes`); threshold: z of the (family-wise) confidence."""

    root: Path
    reference: str
    band_hz: tuple[float, float]
    confidence: float
    threshold: float
    fs_hz: float
    options: StudyOptions
    responses: tuple[Channel, ...]
    channel_levels: dict[str, dict[str, dict[float, LevelFrf]]]
    per_channel_confidence: float
    per_channel_threshold: float
    detections: list[Detection]
    false_alarm_tests: list[Detection]
    decisions: list[Decision]
    false_alarm_decisions: list[Decision]
    confusion: dict[str, object] | None
    truth: dict[str, bool | None]
    runs: tuple[RunRecord, ...]
    problems: list[Problem] = field(default_factory=list)
    software: dict[str, str] = field(default_factory=dict)
    config_yaml: str = ""
    notes: list[Problem] = field(default_factory=list)   # of used runs: not a partial result
    modes: list[LevelMode] = field(default_factory=list)
    friction_force_n: dict[str, dict[float, float | None]] = field(default_factory=dict)
    """The friction force used for beta (N) per scenario and level: `options.friction_force_n`,
    else the runs' own; None where unknown."""

    @property
    def primary(self) -> str | None:
        """The primary response's name (`analysis.responses.primary`), None without any."""
        found = primary(self.responses)
        return None if found is None else found.name

    @property
    def levels(self) -> dict[str, dict[float, LevelFrf]]:
        """The primary response's levels: scenario -> level_n (N) -> LevelFrf."""
        return self.channel_levels.get(self.primary or "", {})

    @property
    def partial(self) -> bool:
        """True when any run, level or comparison was left out."""
        return bool(self.problems)


def analyze(data: CampaignData, options: StudyOptions = StudyOptions()) -> StudyResult:
    """The whole analysis of the module docstring on already scanned runs."""
    problems = [Problem(r.label, f"left out: {r.reason}") for r in data.left_out()]
    reference = options.reference or _most_common(r.reference for r in data.runs) \
        or DEFAULT_REFERENCE
    runs, fs_hz, responses = _consistent(data.runs, reference, problems)
    data = data.replace_runs(runs)
    used = data.used()
    band = _most_common(r.band_hz for r in runs if r.used) or DEFAULT_BAND_HZ
    confidence = options.confidence or _most_common(r.confidence for r in runs) \
        or DEFAULT_CONFIDENCE
    c_m = per_channel_confidence(confidence, max(len(responses), 1), options.correction)
    channel_levels = {c.name: _levels(used, c.name, options, problems) for c in responses}
    if reference not in used:
        problems.append(Problem(str(data.root), f"reference scenario {reference!r} not found "
                                f"among the usable scenarios {sorted(used)}: no detections"))
    friction = {s: {q: options.friction_force_n or _friction(rs) for q, rs in lv.items()}
                for s, lv in used.items()}
    detections = [d for c in responses for d in _detections(
        channel_levels[c.name], used, reference, friction, band, c_m, options, problems, c.name)]
    splits = [d for c in responses for d in _false_alarms(
        used.get(reference, {}), reference, friction.get(reference, {}), band, c_m, options,
        problems, c.name)]
    order = [c.name for c in responses]
    detections, decisions = _decide(detections, list(used), order, confidence, options)
    splits, split_decisions = _decide(splits, list(used), order, confidence, options)
    truth = _truths(runs, reference)
    table = None
    verdicts = decisions + split_decisions
    if verdicts and all(truth.get(d.scenario) is not None for d in verdicts):
        table = confusion(verdicts, {k: bool(v) for k, v in truth.items()})
    return StudyResult(
        root=data.root, reference=reference, band_hz=band, confidence=confidence,
        threshold=z_threshold(confidence), fs_hz=fs_hz, options=options, responses=responses,
        channel_levels=channel_levels, per_channel_confidence=c_m,
        per_channel_threshold=z_threshold(c_m), detections=detections,
        false_alarm_tests=splits, decisions=decisions, false_alarm_decisions=split_decisions,
        confusion=table, truth=truth, runs=runs, problems=list(dict.fromkeys(problems)),
        software=_software(runs),
        notes=[Problem(r.label, r.note) for r in runs if r.used and r.note],
        modes=[m for c in responses for m in _modes(channel_levels[c.name], used, friction, band,
                                                      c.name)],
        config_yaml=next((r.config_yaml for r in runs if r.scenario == reference and r.used),
                         next((r.config_yaml for r in runs if r.config_yaml), "")),
        friction_force_n=friction)


def _decide(tests: list[Detection], scenarios: list[str], responses: list[str],
            confidence: float, options: StudyOptions) -> tuple[list[Detection], list[Decision]]:
    """The tests in scenario, level, response order, and one decision per scenario and level."""
    tests = sorted(tests, key=lambda d: (scenarios.index(d.scenario), d.level_n,
                                         responses.index(d.response)))
    groups: dict[tuple[str, float], list[Detection]] = {}
    for d in tests:
        groups.setdefault((d.scenario, d.level_n), []).append(d)
    return tests, [decide(g, confidence=confidence, channels=len(responses),
                          correction=options.correction) for g in groups.values()]


def _consistent(runs: tuple[RunRecord, ...], reference: str, problems: list[Problem]
                ) -> tuple[tuple[RunRecord, ...], float, tuple[Channel, ...]]:
    """Leave out used runs with a run_id seen before, or whose sample rate, FRF grid, analysis
    band or response channels differ from the reference's (the most common among the reference
    runs, else all runs); the sample rate (Hz) and the response channels."""
    used = [r for r in runs if r.used]
    basis = [r for r in used if r.scenario == reference] or used
    fs = _most_common(r.fs_hz for r in basis)
    grid = _most_common(_grid_key(r) for r in basis if r.fs_hz == fs)
    band = _most_common(r.band_hz for r in basis)
    responses = _most_common(r.responses for r in basis) or ()
    checked, seen = [], {}
    for r in runs:
        reason = None
        if r.used and r.run_id in seen:
            reason = f"duplicate run_id {r.run_id!r}: also in {seen[r.run_id]}"
        elif r.used and r.fs_hz != fs:
            reason = f"sample rate {r.fs_hz:g} Hz differs from {fs:g} Hz of {reference!r}"
        elif r.used and _grid_key(r) != grid:
            reason = (f"frequency grid {_grid_text(_grid_key(r))} differs from "
                      f"{_grid_text(grid)} of {reference!r} (resolution or excited band)")
        elif r.used and r.band_hz != band:
            reason = f"analysis band {r.band_hz} Hz differs from {band} Hz of {reference!r}"
        elif r.used and r.responses != responses:
            reason = (f"response channels {_names(r.responses)} differ from "
                      f"{_names(responses)} of {reference!r}")
        if reason is not None:
            problems.append(Problem(r.label, f"left out: {reason}"))
            r = r.leave_out(reason)
        elif r.used:
            seen[r.run_id] = r.path
        checked.append(r)
    return tuple(checked), float(fs) if fs is not None else float("nan"), responses


def _names(channels: tuple[Channel, ...]) -> str:
    return "[" + ", ".join(f"{c.name} ({c.quantity} at {c.node} {c.direction})"
                           for c in channels) + "]"


def _levels(used: Mapping[str, Mapping[float, list[RunRecord]]], response: str,
            options: StudyOptions, problems: list[Problem]) -> dict[str, dict[float, LevelFrf]]:
    """The response's `LevelFrf` per scenario and level (problems: levels with no spread)."""
    levels: dict[str, dict[float, LevelFrf]] = {}
    for scenario, by_level in used.items():
        for level_n, runs in by_level.items():
            try:
                level = combine_repetitions({r.run_id: r.estimates[response] for r in runs},
                                            spread=options.spread)
            except DamageError as exc:
                problems.append(Problem(", ".join(r.label for r in runs),
                                        f"{scenario} at {level_n:g} N: no spread: {exc}"))
                continue
            levels.setdefault(scenario, {})[level_n] = level
    return levels


def _detections(levels: Mapping[str, Mapping[float, LevelFrf]],
                used: Mapping[str, Mapping[float, list[RunRecord]]], reference: str,
                friction: Mapping[str, Mapping[float, float | None]], band: tuple[float, float],
                confidence: float, options: StudyOptions, problems: list[Problem],
                response: str) -> list[Detection]:
    """The response's z-test of every other scenario and level at `confidence` (per channel)."""
    detections = []
    safe_levels = levels.get(reference, {})
    for scenario, by_level in levels.items():
        if scenario == reference:
            continue
        for level_n, level in by_level.items():
            where = ", ".join(r.label for r in used[scenario][level_n])
            if level_n not in safe_levels:
                if reference in levels:
                    problems.append(Problem(where, f"{scenario} at {level_n:g} N: no reference "
                                            f"{reference!r} level at {level_n:g} N to compare"))
                continue
            try:
                detections.append(detect(
                    safe_levels[level_n], level, scenario=scenario, level_n=level_n,
                    friction_force_n=friction[scenario][level_n], band_hz=band,
                    sigma=options.sigma, confidence=confidence, response=response))
            except DamageError as exc:
                problems.append(Problem(where, f"{scenario} at {level_n:g} N ({response}): no "
                                        f"decision: {exc}"))
    return detections


def _modes(levels: Mapping[str, Mapping[float, LevelFrf]],
           used: Mapping[str, Mapping[float, list[RunRecord]]],
           friction: Mapping[str, Mapping[float, float | None]],
           band: tuple[float, float], response: str) -> list[LevelMode]:
    """`level_modes` of the response at every scenario and level, on the level's runs."""
    rows = []
    for scenario, by_level in levels.items():
        for level_n, level in by_level.items():
            force = friction[scenario][level_n]
            runs = [r for r in used[scenario][level_n] if r.run_id in level.run_ids]
            rows += level_modes(level, [r.estimates[response] for r in runs],
                                records=[r.record_estimates[response] for r in runs
                                         if response in r.record_estimates],
                                scenario=scenario, level_n=level_n,
                                beta=None if force is None else force / level_n, band_hz=band,
                                response=response)
    return rows


def _false_alarms(by_level: Mapping[float, list[RunRecord]], reference: str,
                  friction: Mapping[float, float | None], band: tuple[float, float],
                  confidence: float, options: StudyOptions, problems: list[Problem],
                  response: str) -> list[Detection]:
    """The response's `false_alarm_split` at every reference level with >= 4 runs."""
    tests = []
    for level_n, runs in by_level.items():
        if len(runs) < 4:
            continue
        try:
            tests.append(false_alarm_split(
                {r.run_id: r.estimates[response] for r in runs}, level_n=level_n,
                scenario=reference, split=options.split,  # type: ignore[arg-type]
                spread=options.spread, friction_force_n=friction.get(level_n), band_hz=band,
                sigma=options.sigma, confidence=confidence, response=response))
        except DamageError as exc:
            problems.append(Problem(f"{reference} at {level_n:g} N",
                                    f"no false-alarm test ({response}): {exc}"))
    return tests


def _truths(runs: tuple[RunRecord, ...], reference: str) -> dict[str, bool | None]:
    """scenario -> damaged (None unknown); the reference is intact by definition."""
    seen: dict[str, set[bool | None]] = {}
    for r in runs:
        if r.scenario is not None:
            seen.setdefault(r.scenario, set()).add(r.damaged)
    truth = {s: next(iter(v)) if len(v) == 1 else None for s, v in seen.items()}
    if reference in truth and truth[reference] is None:
        truth[reference] = False
    return truth


def _friction(runs: list[RunRecord]) -> float | None:
    return _most_common(r.friction_force_n for r in runs)


def _software(runs: tuple[RunRecord, ...]) -> dict[str, str]:
    """The recording software (most common per package) and this analysis's rig version."""
    names = sorted({k for r in runs for k in r.software})
    found = {f"recorded_{k}": _most_common(r.software.get(k) for r in runs) or "?" for k in names}
    return {"analysis_rig": package_version("rig"), "analysis_numpy": np.__version__, **found}


def _grid_key(r: RunRecord) -> tuple[int, float, float]:
    assert r.estimate is not None
    f = r.estimate.f_hz
    return len(f), round(float(f[0]), 9), round(float(f[-1]), 9)


def _grid_text(key: tuple[int, float, float] | None) -> str:
    return "none" if key is None else f"{key[0]} bins {key[1]:g}-{key[2]:g} Hz"


def _most_common(values: Iterable[T | None]) -> T | None:
    """The most frequent non-None value (first seen on ties), None if there is none."""
    counts = Counter(v for v in values if v is not None)
    return counts.most_common(1)[0][0] if counts else None
