"""The `rig` command line: one typer app, one module per command group.

Each group lives in its own module `rig/cli_<group>.py` exposing a `typer.Typer` named `app`, and is
added below (`simulate` now; `acquire`, `analyze`, `view`, `bus`, `plan` later). Group modules
import only typer and `rig.cli_common` at module level, so that `rig --help` stays fast: numpy,
scipy, matplotlib and the physics are imported inside the commands.

Exit codes: 0 success, 1 an unexpected failure, 2 bad input (usage, configuration, parameters).
"""

from __future__ import annotations

from typing import Annotated

import typer

from rig import cli_acquire, cli_analyze, cli_bus, cli_plan, cli_simulate, cli_view

__all__ = ["app", "main"]

app = typer.Typer(
    name="rig",
    help="Control, acquisition, analysis and simulation of a structural-dynamics test rig with "
         "dry-friction joints.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(cli_simulate.app, name="simulate")
app.add_typer(cli_bus.app, name="bus")
app.command("view")(cli_view.view)
cli_acquire.register(app)
cli_analyze.register(app)
cli_plan.register(app)


def _print_version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        typer.echo(f"rig {version('rig')}")
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[bool, typer.Option(
        "--version", help="Print the version and exit.", callback=_print_version,
        is_eager=True)] = False) -> None:
    """Control, acquisition, analysis and simulation of a structural-dynamics test rig."""


def main() -> None:
    """Console-script entry point (`rig`)."""
    app()
