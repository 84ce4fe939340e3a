"""A folder of run files -> one `RunRecord` per file: metadata, data quality, FRF or why left out.

    data = scan_campaign("out/paper", RunSettings(), workers=2)
    data.used()                  # {scenario: {level_n: [RunRecord, ...]}}, repetition order
    data.left_out()              # [RunRecord] with .reason

Any folder works: every `*.h5` below it (the campaign's `aside/` excepted, it holds interrupted
runs set aside before a rerun) is one run, grouped by its own metadata (`scenario`, `level_n`,
`repetition`, `run_id`, `friction_force_n`, `damaged`, as `rig.campaign` writes them) and its
resolved configuration (`analysis`, `reference`, `chirp`). Runs are read one at a time, each in a
worker process when `workers > 1` or on a cluster's worker (`sim.schema.executor`, by absolute
path), and reduced there to the run's FRF over the excited band: a campaign's samples are never
held at once. Each response channel of the run's channel table (`analysis.responses`; all of
them, or those `RunSettings.responses` names) gets its own FRF against the force, `estimates`
by channel name; `estimate` is the primary response's (the driven point's displacement).

A run is left out, with its reason, when its file is unreadable (corrupt, truncated, not a run
file), it lacks scenario or level metadata, it is incomplete or aborted, it has none of the
response channels asked for, its force or a response column is missing or has NaN/inf samples,
its control error (the stop record's `control_max_deviation_db`) is beyond
`max_control_error_db`, an FRF cannot be estimated (too short), or a response's mean coherence
over the analysis band is below `min_coherence`. Checks across runs (sample rates, bands, the
responses): `analysis.study`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from analysis.dataset import RunFileError, read_run
from analysis.defaults import (
    DEFAULT_BAND_HZ,
    DEFAULT_ESTIMATOR,
    DEFAULT_MAX_CONTROL_ERROR_DB,
    DEFAULT_MIN_COHERENCE,
    DEFAULT_RESOLUTION_HZ,
    DEFAULT_WINDOW,
)
from analysis.frf import Estimator, FrfError, FrfEstimate, frf_with_coherence, whole_record_frf
from analysis.responses import primary, select
from analysis.run_config import RunConfig, run_config
from sim.schema.channels import DEFAULT_TABLE, Channel, column
from sim.schema.executor import Executor, LocalExecutor, Progress
from sim.schema.runfile import run_files

__all__ = ["CampaignData", "CampaignDataError", "RunRecord", "RunSettings", "read_record",
           "scan_campaign"]



class CampaignDataError(ValueError):
    """The data folder or a setting is unusable; the message names it, expected vs actual."""


@dataclass(frozen=True)
class RunSettings:
    """How each run is reduced. None means: from the run's configuration, else the default.

    resolution_hz (Hz): FRF bin spacing, segments of 1 / resolution s (default 0.05 Hz);
    band_hz (Hz): the analysis band (default the campaign's, else 1-7 Hz); frf_band_hz (Hz): where
    the FRF is kept (default the excited chirp band, clipped to [resolution, fs / 2]);
    max_control_error_db (dB): leave out runs whose control deviated more (inf: never);
    min_coherence (1): leave out runs whose mean coherence over the band is lower (0: never);
    campaign_identity: the campaign folder's (its manifest's `identity`): leave out runs whose
    metadata names another campaign (None: not checked), or with `include_foreign` use them,
    each with a note.
    """

    resolution_hz: float | None = None
    band_hz: tuple[float, float] | None = None
    frf_band_hz: tuple[float, float] | None = None
    estimator: Estimator = DEFAULT_ESTIMATOR
    window: str = DEFAULT_WINDOW
    max_control_error_db: float = DEFAULT_MAX_CONTROL_ERROR_DB
    min_coherence: float = DEFAULT_MIN_COHERENCE
    campaign_identity: str | None = None
    include_foreign: bool = False
    responses: tuple[str, ...] | None = None
    """The response channels to analyse, by name (None: every response of each run's table)."""

    def __post_init__(self) -> None:
        for name in ("band_hz", "frf_band_hz"):
            band = getattr(self, name)
            if band is not None and not (len(band) == 2 and 0 <= band[0] < band[1]):
                raise CampaignDataError(f"{name}: expected (low, high) with 0 <= low < high Hz, "
                                        f"got {band!r}")
        if self.resolution_hz is not None and not self.resolution_hz > 0:
            raise CampaignDataError(f"resolution_hz: expected > 0 Hz, got {self.resolution_hz!r}")
        if not self.max_control_error_db >= 0:
            raise CampaignDataError(f"max_control_error_db: expected >= 0 dB, got "
                                    f"{self.max_control_error_db!r}")
        if not 0 <= self.min_coherence <= 1:
            raise CampaignDataError(f"min_coherence: expected 0 <= min_coherence <= 1, got "
                                    f"{self.min_coherence!r}")


@dataclass(frozen=True)
class RunRecord:
    """One run file reduced: identity, data quality, the FRF (None when left out) and why not.

    fs_hz (Hz); band_hz: the analysis band used (Hz); control_*_db: the stop record's force-level
    deviation (dB, NaN when unknown); lateness_*_s (s); bad_cycles: lost frames / WKC errors;
    rows_lost: rows dropped by the ring or not written; mean_coherence over band_hz (1) of the
    primary response, coherences: of each response; channels: the run's channel table,
    responses: the response channels analysed; estimates and record_estimates: their Welch and
    whole-record FRFs by channel name (in the channel's SI unit per N);
    campaign_identity: the metadata's ("" unknown: a file written before it was recorded);
    note: something the report says of a run that is used (e.g. of another campaign, included).
    """

    path: Path
    run_id: str
    scenario: str | None = None
    level_n: float | None = None
    repetition: int = 0
    campaign: str = ""
    campaign_identity: str = ""
    damaged: bool | None = None
    friction_force_n: float | None = None
    status: str = "unreadable"
    reason: str | None = None
    fs_hz: float = math.nan
    band_hz: tuple[float, float] = DEFAULT_BAND_HZ
    reference: str | None = None
    confidence: float | None = None
    mode: str = ""
    control_max_db: float = math.nan
    control_rms_db: float = math.nan
    lateness_p99_s: float = math.nan
    lateness_max_s: float = math.nan
    bad_cycles: int = -1
    rows_lost: int = -1
    mean_coherence: float = math.nan
    coherences: Mapping[str, float] = field(default_factory=dict)
    software: Mapping[str, str] = field(default_factory=dict)
    config_yaml: str = ""
    channels: tuple[Channel, ...] = DEFAULT_TABLE
    responses: tuple[Channel, ...] = ()
    estimates: Mapping[str, FrfEstimate] = field(default_factory=dict)
    record_estimates: Mapping[str, FrfEstimate] = field(default_factory=dict)
    """The whole-record FRFs (`analysis.frf.whole_record_frf`) on the same band, for modal fits."""
    note: str | None = None

    @property
    def primary(self) -> str | None:
        """The name of the primary response analysed (`analysis.responses.primary`)."""
        found = primary(self.responses)
        return None if found is None else found.name

    @property
    def estimate(self) -> FrfEstimate | None:
        """The primary response's Welch FRF (None when left out)."""
        return self.estimates.get(self.primary or "")

    @property
    def record_estimate(self) -> FrfEstimate | None:
        """The primary response's whole-record FRF (None when left out)."""
        return self.record_estimates.get(self.primary or "")

    @property
    def used(self) -> bool:
        """True when the run has an FRF and no reason to leave it out."""
        return self.reason is None and bool(self.estimates)

    @property
    def label(self) -> str:
        """`FILE (run RUN_ID)` for messages."""
        return f"{self.path} (run {self.run_id})"

    def leave_out(self, reason: str) -> RunRecord:
        """The same record marked as left out for `reason` (its FRF dropped)."""
        return replace(self, reason=reason, estimates={}, record_estimates={})


@dataclass(frozen=True)
class CampaignData:
    """Every run file found below `root`, in path order."""

    root: Path
    runs: tuple[RunRecord, ...]

    def used(self) -> dict[str, dict[float, list[RunRecord]]]:
        """Used runs by scenario, then level (N), each list in repetition order."""
        groups: dict[str, dict[float, list[RunRecord]]] = {}
        for run in sorted(self.runs, key=lambda r: (r.repetition, r.run_id)):
            if run.used:
                assert run.scenario is not None and run.level_n is not None
                groups.setdefault(run.scenario, {}).setdefault(run.level_n, []).append(run)
        return {s: dict(sorted(levels.items())) for s, levels in groups.items()}

    def left_out(self) -> list[RunRecord]:
        """The runs not used, each with its reason."""
        return [r for r in self.runs if not r.used]

    def replace_runs(self, runs: tuple[RunRecord, ...]) -> CampaignData:
        """The same folder with updated records (checks across runs mark some as left out)."""
        return replace(self, runs=runs)


def scan_campaign(root: str | Path, settings: RunSettings = RunSettings(), *,
                  workers: int | None = None, executor: Executor | None = None,
                  progress: Progress | None = None) -> CampaignData:
    """Reduce every run file below `root` (path order) on `executor`, default `workers` local
    processes (one per core, never more than files; 1 reads them in this process). A cluster's
    workers read the files where this host does: each must see them (checked first)."""
    try:
        files = run_files(root)
    except RunFileError as exc:
        raise CampaignDataError(str(exc)) from None
    base = (Path(root) if Path(root).is_dir() else Path(root).parent).absolute()
    files = [p.absolute() for p in files]  # a worker's cwd is not this one's
    executor = executor or LocalExecutor(workers or os.cpu_count() or 1)
    executor.check_visible(files)
    tasks = [(p, settings, base) for p in files]

    def crashed(i: int, why: str) -> RunRecord:  # a reader's process died on this file
        shown = _shown(files[i], base)
        return RunRecord(path=shown, run_id=str(shown),
                         reason=f"unreadable run file: reading it, {why}")

    records = executor.map(read_record, tasks, progress, crashed)
    return CampaignData(root=Path(root), runs=tuple(records))


def _shown(path: Path, base: Path | None) -> Path:
    """`path` as the report names it: relative to the campaign folder `base` when below it."""
    return path.relative_to(base) if base is not None and path.is_relative_to(base) else path


def read_record(path: Path, settings: RunSettings, base: Path | None = None) -> RunRecord:
    """One run file -> its `RunRecord`. Never raises for a bad file, whatever is wrong in it: the
    run is left out with the reason instead, and the other runs are read."""
    shown = _shown(path, base)
    try:
        return _read_record(path, shown, settings)
    except Exception as exc:  # one crafted file must not end the analysis of the others
        return RunRecord(path=shown, run_id=str(shown),
                         reason=f"unreadable run file: {type(exc).__name__}: {_first_line(exc)}")


def _read_record(path: Path, shown: Path, settings: RunSettings) -> RunRecord:
    try:
        run = read_run(path)
    except (RunFileError, OSError, KeyError, ValueError) as exc:
        return RunRecord(path=shown, run_id=str(shown),
                         reason=f"unreadable run file: {_first_line(exc)}")
    stop = run.stop
    if "scenario" not in run.metadata or "level_n" not in run.metadata:
        return RunRecord(path=shown, run_id=str(run.metadata.get("run_id", shown)),
                         status=run.end_status,
                         reason="no scenario/level_n in the run's metadata: not a campaign run")
    try:
        meta = run.run_metadata()
        fs_hz = 1.0 / _positive(run.start.get("cycle_s"), "start.cycle_s")
    except RunFileError as exc:
        return RunRecord(path=shown, run_id=str(shown), status=run.end_status,
                         reason=f"bad run metadata: {str(exc).removeprefix(f'{path}: ')}")
    try:
        config = run_config(run.config_yaml)
    except RunFileError as exc:
        return RunRecord(path=shown, run_id=meta.run_id, status=run.end_status,
                         reason=f"bad run configuration: {exc}")
    record = RunRecord(
        path=shown, run_id=meta.run_id, scenario=meta.scenario, level_n=meta.level_n,
        repetition=meta.repetition, campaign=meta.campaign,
        campaign_identity=meta.campaign_identity, damaged=meta.truth,
        friction_force_n=_number(meta.friction_force_n) or config.friction_force_n,
        status=run.end_status, fs_hz=fs_hz,
        band_hz=settings.band_hz or config.band_hz or DEFAULT_BAND_HZ,
        reference=config.reference, confidence=config.confidence,
        mode=str(run.start.get("mode", "")),
        control_max_db=_number(stop.get("control_max_deviation_db"), math.nan),
        control_rms_db=_number(stop.get("control_rms_deviation_db"), math.nan),
        lateness_p99_s=_number(stop.get("lateness_p99_s"), math.nan),
        lateness_max_s=_number(stop.get("lateness_max_s"), math.nan),
        bad_cycles=_count(stop.get("bad_cycles", -1)),
        rows_lost=_count(stop.get("rows_dropped", 0)) + _count(stop.get("rows_not_recorded", 0)),
        software={k.removeprefix("software_"): str(v) for k, v in run.start.items()
                  if k.startswith("software_")},
        config_yaml=run.config_yaml, channels=run.channels,
        responses=tuple(select(run.channels, settings.responses)))
    foreign = _foreign(record, settings.campaign_identity)
    if foreign is not None and not settings.include_foreign:
        return record.leave_out(f"{foreign} (--include-foreign uses it)")
    if foreign is not None:
        record = replace(record, note=f"{foreign}: included (--include-foreign)")
    reason = _header_problem(record, settings)
    if reason is not None:
        return record.leave_out(reason)
    return _with_frf(record, run, config, settings)


def _foreign(record: RunRecord, identity: str | None) -> str | None:
    """Why the run is of another campaign than the folder's `identity` (None: it is not, or not
    checked). A run without an identity (written before rig recorded it) goes by its name."""
    if identity is None or record.campaign_identity == identity:
        return None
    if not record.campaign_identity:
        if record.campaign == identity.rsplit(":", 1)[0]:
            return None
        return (f"of another campaign: {record.campaign!r} (identity unknown), the folder's "
                f"manifest is of {identity!r}")
    return (f"of another campaign: {record.campaign_identity!r}, the folder's manifest is of "
            f"{identity!r}")


def _first_line(exc: BaseException) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _header_problem(record: RunRecord, settings: RunSettings) -> str | None:
    if record.scenario is None or record.level_n is None:
        return "no scenario/level_n in the run's metadata: not a campaign run"
    if record.status != "complete":
        return record.status
    if record.control_max_db > settings.max_control_error_db:
        return (f"control error: max deviation {record.control_max_db:.2f} dB > "
                f"max_control_error_db = {settings.max_control_error_db:g} dB")
    return None


def _with_frf(record: RunRecord, run: Any, config: RunConfig,
              settings: RunSettings) -> RunRecord:
    """The FRF of each response over the FRF band, or the record left out with the reason."""
    if not record.responses:
        return record.leave_out(_no_response(record.channels, settings.responses))
    end = _count(run.stop.get("ramp_start_cycle", -1))
    rows = slice(0, end if end > 0 else None)  # the chirp, without the ramp-down to 0 V
    names = ["force_n", *(column(c) for c in record.responses)]
    try:
        columns = [run.column(name)[rows] for name in names]
    except RunFileError as exc:
        return record.leave_out(f"unreadable run file: {exc}")
    for name, values in zip(names, columns, strict=True):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            return record.leave_out(f"NaNs: {bad.size} non-finite samples in {name} "
                                    f"(rows {bad[0]}-{bad[-1]})")
    resolution = settings.resolution_hz or config.resolution_hz or DEFAULT_RESOLUTION_HZ
    frf_band = settings.frf_band_hz or _excited_band(config, resolution, record.fs_hz)
    estimates, records, coherences = {}, {}, {}
    lo, hi = record.band_hz
    for channel, response in zip(record.responses, columns[1:], strict=True):
        try:
            estimate = frf_with_coherence(columns[0], response, record.fs_hz,
                                          window=settings.window, estimator=settings.estimator,
                                          band_hz=frf_band, resolution_hz=resolution)
            records[channel.name] = whole_record_frf(columns[0], response, record.fs_hz,
                                                     estimator=settings.estimator,
                                                     band_hz=frf_band)
        except FrfError as exc:
            return record.leave_out(f"no FRF: {exc}")
        in_band = (estimate.f_hz >= lo) & (estimate.f_hz <= hi)
        if not np.any(in_band):
            return record.leave_out(f"band_hz: expected bins within {record.band_hz} Hz, the "
                                    f"FRF covers {estimate.f_hz[0]:g}-{estimate.f_hz[-1]:g} Hz")
        estimates[channel.name] = estimate
        coherences[channel.name] = float(np.mean(estimate.coherence[in_band]))
    record = replace(record, mean_coherence=coherences[record.primary or ""],
                     coherences=coherences, estimates=estimates, record_estimates=records)
    # the primary response's coherence decides whether the run is used; another channel's low
    # coherence (a sensor far from the motion at a low level) is said, and the channel kept: its
    # spread over the repetitions carries its noise into its own z-test
    low = [(name, value) for name, value in coherences.items() if value < settings.min_coherence]
    limit = f"over {lo:g}-{hi:g} Hz < min_coherence = {settings.min_coherence:g}"
    for name, value in low:
        if name == record.primary:
            which = "" if list(coherences) == [record.primary] else f" of {name!r}"
            return record.leave_out(f"low coherence{which}: mean {value:.3f} {limit}")
    if low:
        said = "; ".join(f"low coherence of {name!r}: mean {value:.3f} {limit} (kept)"
                         for name, value in low)
        record = replace(record, note=f"{record.note}; {said}" if record.note else said)
    return record


def _no_response(channels: Sequence[Channel], names: Sequence[str] | None) -> str:
    """Why a run has no response to analyse."""
    table = [c.name for c in channels if not c.reference]
    if names is None:
        return "no response channel in the run's channel table (only the reference force)"
    return f"none of the response channels {list(names)} in the run's table (it has {table})"


def _excited_band(config: RunConfig, resolution: float, fs_hz: float) -> tuple[float, float]:
    """The chirp's band from the run's configuration (default 0-10 Hz) within [res, fs / 2]."""
    lo = max(config.f_start_hz or 0.0, resolution)
    hi = config.f_stop_hz if config.f_stop_hz is not None else 10.0
    return lo, min(hi, fs_hz / 2)


def _number(value: Any, default: float | None = None) -> Any:
    """A finite number (a bool is none), else `default` (NaN is the recorder's "not known")."""
    if isinstance(value, bool):
        return default
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        return default
    return number if math.isfinite(number) else default


def _count(value: Any) -> int:
    """A count of the stop record; -1 (not known) for anything but an integer."""
    number = _number(value)
    return int(number) if number is not None and number == int(number) else -1


def _positive(value: Any, key: str) -> float:
    """A finite number > 0, else `RunFileError` naming `key`."""
    number = _number(value)
    if number is None or number <= 0:
        raise RunFileError(f"{key}: expected a number > 0, got {value!r}")
    return number
