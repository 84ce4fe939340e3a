"""`rig analyze DATA_DIR`: FRFs per scenario and level, the damage z-test, the report.

Reads every run file below DATA_DIR (a campaign folder or any folder of run files), writes
`OUT/report.html` (default OUT: DATA_DIR/analysis), and on request `--json` and `--uff`; prints the
decisions. With a prediction of `rig plan` (DATA_DIR/plan.json, or `--plan FILE`) the report and
the terminal set it beside the measurement per damaged scenario and level (`analysis.planned`).
Problems (a corrupt or incomplete file, NaNs, a missing reference, differing sample
rates or bands, fewer than 2 repetitions) are printed on stderr naming the file and run; the rest
is analysed.

Every response channel of the runs' channel table is analysed against the reference force (its
FRF, z-test and modes), one decision per damaged scenario and level across them with the Šidák
correction (docs/frf-and-damage.md); `--response NAME` (repeatable) restricts the channels, a name
that no run has exits 2 naming it and the channels there are.

Exit codes: 0 complete result; 1 an unexpected failure; 2 bad input, nothing written (no such
folder, no run files, a bad option, no usable run at all, a `--plan` file unreadable or of another
campaign); 3 partial result: the outputs are written but some runs, levels or comparisons were
left out (listed on stderr and in the report), a run of another campaign than the folder's
manifest among them (`--include-foreign` uses such runs, each named in a note).
A found DATA_DIR/plan.json that is unreadable or of another campaign is a warning, not a problem.
With `--cluster ADDRESS` (or RIG_CLUSTER) a Dask cluster's workers read the run files, which must be
on storage each of them sees (checked first, exit 2), and return the FRFs; this host writes every
output (docs/cluster.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from rig.cli.common import ClusterOption, JsonOption, fail, input_errors, new_file, task_progress

if TYPE_CHECKING:
    from analysis.planned import PlanComparison
    from analysis.study import StudyResult

__all__ = ["EXIT_PARTIAL", "analyze", "register"]

EXIT_PARTIAL = 3


@dataclass(frozen=True)
class _Exports:
    """The output files asked for (None: not asked)."""

    json: Path | None
    uff: Path | None
    per_run: bool
    mat: Path | None
    tables: Path | None


def _new_tables(param: typer.CallbackParam, folder: Path | None) -> Path | None:
    """`--tables DIR`: its two files must be new (exit 2 before anything runs)."""
    from analysis.export import TABLE_FILES

    for name in TABLE_FILES if folder is not None else ():
        new_file(param, folder / name)
    return folder


def analyze(
        data_dir: Annotated[Path, typer.Argument(
            help="Campaign folder (or any folder of run files, searched recursively).",
            show_default=False)],
        reference: Annotated[str | None, typer.Option(
            "--reference", help="The intact scenario (default: the campaign's, else 'safe').",
            show_default=False)] = None,
        band: Annotated[tuple[float, float] | None, typer.Option(
            "--band", help="Analysis band F_LOW F_HIGH, Hz (default: the campaign's, else 1 7).",
            show_default=False)] = None,
        out: Annotated[Path | None, typer.Option(
            "--out", help="Folder of report.html (default: DATA_DIR/analysis).",
            file_okay=False, show_default=False)] = None,
        json: JsonOption = None,
        uff: Annotated[Path | None, typer.Option(
            "--uff", help="Write the mean FRFs (and coherences) as UFF dataset 58 (new file).",
            dir_okay=False, show_default=False, callback=new_file)] = None,
        per_run: Annotated[bool, typer.Option(
            "--per-run", help="With --uff: each used run's FRF too, after its level's mean.")
        ] = False,
        mat: Annotated[Path | None, typer.Option(
            "--mat", help="Write the FRFs and decisions as a MATLAB .mat file (new file).",
            dir_okay=False, show_default=False, callback=new_file)] = None,
        tables: Annotated[Path | None, typer.Option(
            "--tables", help="Write frfs.csv and detections.csv into this folder (new files).",
            file_okay=False, show_default=False, callback=_new_tables)] = None,
        friction_force: Annotated[float | None, typer.Option(
            "--friction-force", help="Friction force at the joint, N, for beta = F / Q0 "
                                     "(default: the campaign's).", show_default=False)] = None,
        confidence: Annotated[float | None, typer.Option(
            "--confidence", help="Confidence of the z-test (default: the campaign's, else "
                                 "0.9973002, z = 3).", show_default=False)] = None,
        resolution: Annotated[float | None, typer.Option(
            "--resolution", help="FRF resolution, Hz: segments of 1 / resolution s (default: "
                                 "the campaign's, else 0.05).", show_default=False)] = None,
        estimator: Annotated[str, typer.Option(
            "--estimator", help="H1 (noise on the displacement) or H2.")] = "H1",
        spread: Annotated[str, typer.Option(
            "--spread", help="Reading of |X_S - X_D| and sigma_S: magnitude, db or complex "
                             "(docs/frf-and-damage.md).")] = "magnitude",
        sigma: Annotated[str, typer.Option(
            "--sigma", help="sigma_S per_frequency or one band value.")] = "per_frequency",
        max_control_error: Annotated[float, typer.Option(
            "--max-control-error-db", help="Leave out runs whose force level deviated more, "
                                           "dB.")] = 3.0,
        min_coherence: Annotated[float, typer.Option(
            "--min-coherence", help="Leave out runs whose mean coherence over the band is "
                                    "lower.")] = 0.3,
        workers: Annotated[int | None, typer.Option(
            "--workers", help="Processes reading runs (default: one per core).",
            show_default=False)] = None,
        plan: Annotated[Path | None, typer.Option(
            "--plan", help="rig plan's prediction to set beside the measurement (default: "
                           "DATA_DIR/plan.json if there).", dir_okay=False, show_default=False)
        ] = None,
        include_foreign: Annotated[bool, typer.Option(
            "--include-foreign", help="Use runs of another campaign than the folder's manifest "
                                      "(default: left out, a partial result).")] = False,
        cluster: ClusterOption = None,
        response: Annotated[list[str] | None, typer.Option(
            "--response", help="Analyse only this response channel (repeatable; default: every "
                               "response of the runs' channel table).", show_default=False)
        ] = None,
) -> None:
    """Analyse recorded runs: FRF per scenario and level, damage z-test of Eq. (28), report."""
    with input_errors():
        from analysis.campaign_data import RunSettings, scan_campaign
        from analysis.study import StudyOptions
        from analysis.study import analyze as run_study
        from rig.manifest import ANALYSIS
        from sim.schema.executor import open_executor

        _choice("--estimator", estimator, ("H1", "H2"))
        _choice("--spread", spread, ("magnitude", "db", "complex"))
        _choice("--sigma", sigma, ("per_frequency", "band"))
        identity, warnings = _identity(Path(data_dir))
        settings = RunSettings(resolution_hz=resolution, band_hz=band, estimator=estimator,
                               max_control_error_db=max_control_error,
                               min_coherence=min_coherence, campaign_identity=identity,
                               include_foreign=include_foreign,
                               responses=tuple(response) if response else None,
                               )  # type: ignore[arg-type]
        with open_executor(cluster, workers) as executor:
            data = scan_campaign(data_dir, settings, executor=executor,
                                 progress=task_progress("rig analyze"))
        _check_responses(data, response)
        unknown = sum(r.used and not r.campaign_identity for r in data.runs)
        if identity is not None and unknown:
            warnings.append(f"{unknown} run(s) without a campaign identity (written before rig "
                            f"recorded it): taken as of the folder's campaign by their name")
        if not any(r.used for r in data.runs):
            fail([f"{r.label}: {r.reason}" for r in data.runs]
                 + [f"error: {data_dir}: no usable run"])
        result = run_study(data, StudyOptions(
            reference=reference, confidence=confidence, spread=spread,  # type: ignore[arg-type]
            sigma=sigma, friction_force_n=friction_force))  # type: ignore[arg-type]
        comparison = _plan(result, Path(data_dir), plan, identity)
        _write(result, comparison, out or Path(data_dir) / ANALYSIS,
               _Exports(json, uff, per_run, mat, tables))
    for warning in warnings:
        typer.echo(f"warning: {warning}", err=True)
    _print(result, comparison)
    if result.partial:
        raise typer.Exit(EXIT_PARTIAL)


def _check_responses(data: object, names: list[str] | None) -> None:
    """Exit 2 for a `--response` that no readable run's channel table has."""
    available = list(dict.fromkeys(c.name for r in data.runs  # type: ignore[attr-defined]
                                   if r.status != "unreadable" for c in r.channels
                                   if not c.reference))
    unknown = [n for n in names or [] if n not in available]
    if unknown:
        raise typer.BadParameter(f"expected response channels of the runs ({', '.join(available)}"
                                 f"), got {', '.join(map(repr, unknown))}",
                                 param_hint="'--response'")


def _choice(option: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise typer.BadParameter(f"expected one of {', '.join(allowed)}, got {value!r}",
                                 param_hint=f"'{option}'")


def _identity(data_dir: Path) -> tuple[str | None, list[str]]:
    """The campaign identity of the folder's manifest (None: no manifest, a folder of run files,
    or an unreadable one) and the warnings about it."""
    from rig.manifest import FolderError, read_identity

    try:
        return read_identity(data_dir), []
    except FolderError as exc:
        return None, [f"{exc}: the runs' campaign is not checked"]


def _plan(result: StudyResult, data_dir: Path, path: Path | None,
          identity: str | None) -> PlanComparison | None:
    """The plan beside the result: `--plan` must be good (else exit 2); a found one may fail.
    Without the folder's `identity` the plan's campaign is checked by name."""
    from analysis.planned import PLAN_FILE, PlanComparison, PlanFileError, compare, read_plan

    if path is not None:
        return compare(read_plan(path), result, identity)
    found = data_dir / PLAN_FILE
    if not found.exists():
        return None
    try:
        return compare(read_plan(found), result, identity)
    except PlanFileError as exc:
        return PlanComparison(found, None, [], [f"{exc} (the report goes on without it)"])


def _write(result: StudyResult, comparison: PlanComparison | None, out: Path,
           exports: _Exports) -> None:
    from analysis.report import write_html, write_json

    out.mkdir(parents=True, exist_ok=True)
    written = [out / "report.html"]
    write_html(result, written[0], comparison)
    if exports.json is not None:
        write_json(result, exports.json, comparison)
        written.append(exports.json)
    if exports.uff is not None:
        from analysis.uff import write_uff_channels

        used = [r for r in result.runs if r.used]
        estimator = next((r.estimate.estimator for r in used if r.estimate), "H1")
        write_uff_channels(exports.uff, result.channel_levels, used[0].channels,
                           estimator=estimator, runs=used if exports.per_run else (),
                           campaign=next((r.campaign for r in used if r.campaign), ""))
        written.append(exports.uff)
    if exports.mat is not None:
        from analysis.export import write_mat

        write_mat(exports.mat, result)
        written.append(exports.mat)
    if exports.tables is not None:
        from analysis.export import write_csv

        written += write_csv(exports.tables, result)
    for path in written:
        typer.echo(f"wrote {path}", err=True)


def _print(result: StudyResult, comparison: PlanComparison | None) -> None:
    """Problems, notes and plan warnings on stderr; the decisions (and the plan's) on stdout."""
    for problem in result.problems:
        typer.echo(f"problem: {problem}", err=True)
    for note in result.notes:
        typer.echo(f"note: {note}", err=True)
    for warning in comparison.warnings if comparison else []:
        typer.echo(f"warning: {warning}", err=True)
    used = sum(r.used for r in result.runs)
    typer.echo(f"{used} of {len(result.runs)} runs used; reference {result.reference!r}; band "
               f"{result.band_hz[0]:g}-{result.band_hz[1]:g} Hz; z = {result.threshold:.3f}")
    several = len(result.responses) > 1
    if several:
        typer.echo(f"{len(result.responses)} response channels "
                   f"({', '.join(c.name for c in result.responses)}), {result.options.correction}:"
                   f" per channel z = {result.per_channel_threshold:.3f}")
    typer.echo(f"{'scenario':<16} {'Q0 N':>7} {'beta':>7} {'eps':>9} {'decision':<13} "
               f"{'reps':>4} {'ref':>4}" + (" response" if several else ""))
    for d in result.detections + result.false_alarm_tests:
        name = d.scenario + (" (split)" if d.scenario == result.reference else "")
        beta = "-" if d.beta is None else f"{d.beta:.3g}"
        typer.echo(f"{name:<16} {d.level_n:7g} {beta:>7} {d.error:9.3g} "
                   f"{'DETECTED' if d.detected else 'not detected':<13} {d.repetitions:4d} "
                   f"{d.reference_repetitions:4d}" + (f" {d.response}" if several else ""))
    for v in result.decisions + result.false_alarm_decisions if several else []:
        name = v.scenario + (" (split)" if v.scenario == result.reference else "")
        typer.echo(f"decision {name} at {v.level_n:g} N: "
                   + (f"DETECTED by {', '.join(v.detected_by)}" if v.detected
                      else "not detected"))
    if result.confusion is not None:
        c = result.confusion
        typer.echo(f"truth known: {c['detected']} detected, {c['missed']} missed, "
                   f"{c['false_alarms']} false alarms, {c['correct_rejections']} correct "
                   f"rejections")
    if comparison is not None and comparison.rows:
        _print_plan(comparison)
    typer.echo("result: " + ("PARTIAL (see the problems above)" if result.partial
                             else "complete"))


def _print_plan(comparison: PlanComparison) -> None:
    """Predicted (rig plan) beside measured, one row per damaged scenario and level."""
    from analysis.planned import decision_text, number_text

    typer.echo(f"predicted ({comparison.path}, {comparison.seeds} seeds) beside measured:")
    typer.echo(f"{'scenario':<16} {'Q0 N':>7} {'beta':>7} {'eps plan':>9} {'eps meas':>9} "
               f"{'err plan':>9} {'err meas':>9} {'plan':<13} {'measured':<13} agree")
    for r in comparison.rows:
        p, m = r.predicted, r.measured
        typer.echo(f"{r.scenario:<16} {r.level_n:7g} {number_text(r.beta):>7} "
                   f"{number_text(p and p.error):>9} {number_text(m and m.error):>9} "
                   f"{number_text(p and p.error_eq27):>9} {number_text(m and m.error_eq27):>9} "
                   f"{decision_text(p):<13} {decision_text(m):<13} "
                   f"{'-' if r.agree is None else 'yes' if r.agree else 'NO'}")
    typer.echo(comparison.agreement())


def register(app: typer.Typer) -> None:
    """Add `analyze` to the `rig` app."""
    app.command("analyze")(analyze)
