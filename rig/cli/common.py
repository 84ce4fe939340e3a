"""What every `rig` command group shares: exit codes, input-error reporting, multi-value options,
and the `--json/--csv/--plot` outputs.

Imports only typer and the standard library, so that `rig --help` stays fast; the physics and the
writers are imported inside the commands.
"""

from __future__ import annotations

import re
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer
from typer.core import TyperCommand

__all__ = [
    "EXIT_INPUT",
    "ClusterOption",
    "CsvOption",
    "JsonOption",
    "MultiValueCommand",
    "PlotOption",
    "emit",
    "fail",
    "input_errors",
    "new_file",
    "spread_values",
    "task_progress",
]

EXIT_INPUT = 2
"""Exit code for bad input (configuration, parameters, usage), as click uses for usage errors."""

PLOT_SUFFIXES = (".png", ".pdf", ".svg")
PROJECT_PACKAGES = ("rig", "sim", "analysis")


def fail(lines: list[str]) -> NoReturn:
    """Print `lines` to stderr and exit with `EXIT_INPUT`, no traceback."""
    for line in lines:
        typer.echo(line, err=True)
    raise typer.Exit(EXIT_INPUT)


@contextmanager
def input_errors() -> Iterator[None]:
    """Turn the project's input errors into messages on stderr and exit code 2.

    By the project's convention every input error is a `ValueError` subclass defined in the
    project (`PROJECT_PACKAGES`) whose message names the parameter (`sim.model.ModelError`, the
    studies' errors, ...); other ValueErrors propagate as bugs. A
    `sim.schema.configfile.ConfigError`
    carries one line per problem in `.problems` (FILE:LINE: key: message (got value)), all printed.
    An `OSError` (an output file that cannot be written) is reported the same way.
    """
    try:
        yield
    except ValueError as exc:
        if type(exc).__module__.split(".")[0] not in PROJECT_PACKAGES:
            raise  # a plain ValueError (numpy, ...) is a bug: keep its traceback, exit 1
        problems = getattr(exc, "problems", None)
        fail(list(problems) if problems else [f"error: {exc}"])
    except OSError as exc:  # an output file that cannot be written
        where = f"{exc.filename}: " if exc.filename else ""  # else the message names the file
        fail([f"error: {where}{exc.strerror or exc}"])


# A further value of a multi-value option: a number or a START:STOP:N range.
_VALUE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?(:[^:\s]+:[^:\s]+)?$")


def spread_values(args: list[str], options: set[str]) -> list[str]:
    """`--beta 0.1 1 10` -> `--beta 0.1 --beta 1 --beta 10` for the options in `options`.

    After such an option its first token is always its value; the following tokens are values too
    while they look like numbers (or START:STOP:N), so a positional argument after the list is
    left alone. Everything after `--` is left as is.
    """
    out: list[str] = []
    i = 0
    while i < len(args):
        token = args[i]
        out.append(token)
        i += 1
        if token == "--":
            out.extend(args[i:])
            break
        if token in options and i < len(args):
            out.append(args[i])
            i += 1
            while i < len(args) and _VALUE.match(args[i]):
                out.extend((token, args[i]))
                i += 1
    return out


class MultiValueCommand(TyperCommand):
    """A command whose repeatable options also take several values after one flag."""

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        """Spread the values of repeatable options before click parses them."""
        multiple = {opt for p in self.params if getattr(p, "multiple", False)
                    for opt in getattr(p, "opts", ())}
        return super().parse_args(ctx, spread_values(args, multiple))


def new_file(param: typer.CallbackParam, path: Path | None) -> Path | None:
    """The callback of every output-file option (`--json`, `--csv`, `--plot`, `--uff`, `--rrd`):
    an existing file is refused (exit 2) before anything runs. No command overwrites a file it
    is given: it may be another run's result (and UFF and rrd files would be appended to)."""
    if path is not None and path.exists():
        fail([f"error: {param.opts[0]}: expected a new file, got existing {path}; remove it or "
              "choose another name"])
    return path


def _plot_path(param: typer.CallbackParam, path: Path | None) -> Path | None:
    if path is not None and path.suffix.lower() not in PLOT_SUFFIXES:
        raise typer.BadParameter(f"expected a file name ending in {', '.join(PLOT_SUFFIXES)}, "
                                 f"got {str(path)!r}")
    return new_file(param, path)


JsonOption = Annotated[Path | None, typer.Option(
    "--json", help="Write the machine-readable result to this JSON file (new).", dir_okay=False,
    callback=new_file)]
CsvOption = Annotated[Path | None, typer.Option(
    "--csv", help="Write the result as a table to this CSV file (new).", dir_okay=False,
    callback=new_file)]
PlotOption = Annotated[Path | None, typer.Option(
    "--plot", help="Draw the figure into this file (new; .png, .pdf or .svg).", dir_okay=False,
    callback=_plot_path)]


def emit(result: object, json_path: Path | None, csv_path: Path | None,
         plot_path: Path | None) -> None:
    """Print the summary of a study result to stdout and write the requested files."""
    from rig.studies import outputs

    typer.echo(outputs.summary(result))
    if json_path is not None:
        outputs.write_json(json_path, outputs.to_json(result))
    if csv_path is not None:
        outputs.write_csv(csv_path, *outputs.to_table(result))
    if plot_path is not None:
        from rig.studies import plots

        plots.plot(result, plot_path)
    for path in (json_path, csv_path, plot_path):
        if path is not None:
            typer.echo(f"wrote {path}", err=True)


ClusterOption = Annotated[str | None, typer.Option(
    "--cluster", metavar="ADDRESS",
    help="Run the tasks on the Dask scheduler at ADDRESS (e.g. tcp://scheduler.lab:8786; "
         "default: $RIG_CLUSTER, else local processes; docs/cluster.md).", show_default=False)]


def task_progress(label: str) -> Callable[[int, int], None]:
    """A progress callback for an executor's tasks: `label: done/total tasks, ETA` on stderr,
    rewritten in place, when stderr is a terminal (else silent, as in logs and tests)."""
    start = time.monotonic()
    shown = sys.stderr.isatty()

    def report(done: int, total: int) -> None:
        if not shown:
            return
        eta = (time.monotonic() - start) / done * (total - done)
        end = "\n" if done == total else ""
        typer.echo(f"\r{label}: {done}/{total} tasks, ETA {eta:.0f} s  {end}", err=True, nl=False)

    return report
