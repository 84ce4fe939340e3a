"""`rig simulate`: studies of the paper's model from a model YAML file (`configs/paper/*.yaml`).

Thin commands: parse, load the model, call one `rig.studies.simulate` study, print its summary and
write
`--json`, `--csv`, `--plot`. Heavy imports happen inside the commands.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer

from rig.cli.common import (
    ClusterOption,
    CsvOption,
    JsonOption,
    MultiValueCommand,
    PlotOption,
    emit,
    input_errors,
    task_progress,
)

__all__ = ["app", "parse_grid"]

app = typer.Typer(
    help="Simulate the paper's model: modal data, regimes, transmissibility, damage error. "
         "Units are the paper's: rho = omega / sqrt(k/m), beta = F0 / Q0, X in x k / Q0.",
    no_args_is_help=True,
)

ConfigArgument = Annotated[Path, typer.Argument(
    help="Model YAML file, e.g. configs/paper/fig2.yaml (keys: docs/model-files.md).",
    dir_okay=False, show_default=False)]
RHO_HELP = ("Frequency ratios: START:STOP:N (N points, refined around resonances unless "
            "--uniform) or values R1 R2 ... (> 0). Default: the default band "
            "[rho_f/1000, rho_f], rho_f = 2 x the highest natural frequency.")
RhoOption = Annotated[list[str] | None, typer.Option("--rho", help=RHO_HELP, show_default=False)]
UniformOption = Annotated[bool, typer.Option(
    "--uniform", help="Exactly N uniform points for --rho START:STOP:N (no refinement).")]


def parse_grid(tokens: list[str] | None, option: str) -> Any:
    """`--rho`/`--beta` tokens -> None, a `rig.studies.grids.Span` (START:STOP:N) or floats."""
    if not tokens:
        return None
    from rig.studies.grids import Span

    ranges = [t for t in tokens if ":" in t]
    if ranges:
        parts = ranges[0].split(":")
        if len(tokens) > 1 or len(parts) != 3:
            raise typer.BadParameter(f"expected one START:STOP:N or a list of values, got "
                                     f"{' '.join(tokens)!r}", param_hint=f"'{option}'")
        try:
            return Span(float(parts[0]), float(parts[1]), int(parts[2]))
        except ValueError:
            raise typer.BadParameter(f"expected START:STOP:N with numbers and an integer N, got "
                                     f"{tokens[0]!r}", param_hint=f"'{option}'") from None
    try:
        return [float(t) for t in tokens]
    except ValueError as exc:
        raise typer.BadParameter(f"expected numbers, got {exc}", param_hint=f"'{option}'") from None


@contextmanager
def _executor(cluster: str | None) -> Iterator[Any]:
    """The sweeps' executor, with a progress line: the cluster of --cluster or RIG_CLUSTER, else
    two local processes (the sweeps' split, `sim.sweep`); the workers return the points, this host
    writes the files."""
    from sim.schema.executor import Reporting, open_executor

    with open_executor(cluster, workers=2) as executor:
        yield Reporting(executor, task_progress("rig simulate"))


def _load(config: Path) -> Any:
    from sim.model_config import load_model_file

    return load_model_file(config)


@app.command()
def modal(config: ConfigArgument, json: JsonOption = None, csv: CsvOption = None,
          plot: PlotOption = None) -> None:
    """Natural frequencies (/ sqrt(k/m)), modal damping ratios and mass-normalized mode shapes of
    the frictionless and fully-stuck systems, safe and damaged (Tables B.1-B.2, Appendix B)."""
    with input_errors():
        from rig.studies.simulate import modal_study

        emit(modal_study(_load(config)), json, csv, plot)


@app.command(cls=MultiValueCommand)
def regimes(config: ConfigArgument, rho: RhoOption = None,
            beta: Annotated[list[str] | None, typer.Option(
                "--beta", show_default=False,
                help="Friction ratios: values or START:STOP:N (geometric). Default: 40 from 0.05 "
                     "to 1.5 beta_lim.")] = None,
            refine: Annotated[bool, typer.Option(
                "--refine", help="Refine the rho range around resonances (default uniform).")
            ] = False,
            json: JsonOption = None, csv: CsvOption = None, plot: PlotOption = None,
            cluster: ClusterOption = None) -> None:
    """Fig. 2(b): the regime of the exact steady state (continuous, stick-slip, stuck) on a
    (rho, beta) grid, with the linear breakaway frequencies and beta_lim. Default rho: 120
    uniform points from rho_f / 120 to rho_f."""
    with input_errors():
        from rig.studies.simulate import regime_study

        model = _load(config)
        with _executor(cluster) as executor:
            study = regime_study(model, parse_grid(rho, "--rho"), parse_grid(beta, "--beta"),
                                 refine=refine, executor=executor)
        emit(study, json, csv, plot)


@app.command(cls=MultiValueCommand)
def transmissibility(
        config: ConfigArgument,
        beta: Annotated[list[str] | None, typer.Option(
            "--beta", show_default=False,
            help="Friction ratios (>= 0), values or START:STOP:N (geometric). "
                 "Default: 0.25 0.5 1 2 4 (Fig. 3).")] = None,
        rho: RhoOption = None,
        dof: Annotated[int | None, typer.Option(
            "--dof", help="DOF to report, 1-based. Default: the driven DOF.",
            show_default=False)] = None,
        system: Annotated[str, typer.Option(
            "--system", help="Which chain: safe or damaged.")] = "safe",
        uniform: UniformOption = False,
        json: JsonOption = None, csv: CsvOption = None, plot: PlotOption = None,
        cluster: ClusterOption = None) -> None:
    """Fig. 3: steady-state transmissibility (first harmonic, x k / Q0) of one DOF per beta, with
    the frictionless and fully-stuck ones."""
    with input_errors():
        from rig.studies.simulate import transmissibility_study

        model = _load(config)
        with _executor(cluster) as executor:
            study = transmissibility_study(model, parse_grid(beta, "--beta"),
                                           parse_grid(rho, "--rho"), dof=dof, system=system,
                                           refine=not uniform, executor=executor)
        emit(study, json, csv, plot)


@app.command(cls=MultiValueCommand)
def damage(
        config: ConfigArgument,
        beta: Annotated[list[str] | None, typer.Option(
            "--beta", show_default=False,
            help="Friction ratios (>= 0), values or START:STOP:N (geometric). "
                 "Default: 0.1 1 10 (Sec. 3.3).")] = None,
        rho: RhoOption = None,
        band: Annotated[tuple[float, float] | None, typer.Option(
            "--band", help="rho_i rho_f of Eq. (27) inside the grid. Default: the whole grid.",
            show_default=False)] = None,
        difference: Annotated[str, typer.Option(
            "--difference", help="|X_S - X_D| as: complex (modulus of the complex difference), "
                                 "magnitude (difference of magnitudes) or db.")] = "complex",
        uniform: UniformOption = False,
        json: JsonOption = None, csv: CsvOption = None, plot: PlotOption = None,
        cluster: ClusterOption = None) -> None:
    """Figs. 6-13: safe vs damaged driven-point transmissibility per beta, the error of Eq. (27)
    and the normalized error (over the frictionless error), frictionless and fully stuck too."""
    with input_errors():
        from rig.studies.simulate import damage_study

        model = _load(config)
        with _executor(cluster) as executor:
            study = damage_study(model, parse_grid(beta, "--beta"), parse_grid(rho, "--rho"),
                                 band=band, difference=difference, refine=not uniform,
                                 executor=executor)
        emit(study, json, csv, plot)
