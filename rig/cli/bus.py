"""`rig bus`: look at an EtherCAT bus, check a rig bus file against it, make the virtual link.

    rig bus scan --iface ecm0                  the slaves found (position, name, ids, state)
    rig bus check configs/rig/reference.yaml   does the bus match the file? (exit 2 if not)
    rig bus virtual up|down                    the veth pair ecm0 <-> ecs0 for the emulator

`virtual down` removes only a pair rig made (marked with the interface alias
`sim.ethercat.link.MARK`); any other interface is refused (exit 2) and left, and so is a name that
is not an interface name.

The emulator itself is `python -m sim.ethercat --iface ecs0 --bus FILE` (docs/ethercat.md); `rig
acquire` starts it per run, and the veth pair, for a campaign with `rig.emulator`. Scanning and
checking need root (raw sockets); so does the veth pair.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from rig.cli.common import fail, input_errors

__all__ = ["app"]

app = typer.Typer(help="EtherCAT bus: scan it, check a rig bus file against it, make the virtual "
                       "link for the emulated segment.", no_args_is_help=True)

IfaceOption = Annotated[str, typer.Option("--iface", help="Network interface of the bus.")]


def _scan(interface: str) -> list:
    from rig.backends.base import BackendError
    from rig.backends.ethercat import scan

    try:
        return scan(interface)
    except BackendError as exc:
        fail([f"error: {exc}"])


@app.command("scan")
def scan_command(iface: IfaceOption) -> None:
    """List the slaves on the bus: position, name, vendor, product, revision, AL state."""
    from sim.schema.ethercat import state_text

    found = _scan(iface)
    if not found:
        typer.echo(f"no slaves found on {iface}")
        return
    typer.echo(f"{'pos':>3}  {'name':<12} {'vendor':<10} {'product':<10} {'revision':<10} state")
    for f in found:
        typer.echo(f"{f.position:>3}  {f.name:<12} 0x{f.vendor_id:08X} 0x{f.product_code:08X} "
                   f"0x{f.revision:08X} {state_text(f.al_status)}")


@app.command("check")
def check_command(
        rig_file: Annotated[Path, typer.Argument(help="Rig bus file, e.g. "
                                                 "configs/rig/reference.yaml.", dir_okay=False)],
        iface: Annotated[str | None, typer.Option(
            "--iface", help="Interface to scan (default: the file's).")] = None) -> None:
    """Check that the bus has the file's slaves, in order; exit 2 listing the differences."""
    from rig.backends.bus_check import compare_slaves
    from sim.schema.bus import load_bus

    with input_errors():
        config = load_bus(rig_file)
    interface = iface or config.interface
    problems = compare_slaves(config.slaves, _scan(interface))
    if problems:
        fail([f"{rig_file}: the bus on {interface} does not match:", *problems])
    typer.echo(f"{rig_file}: the bus on {interface} matches ({len(config.slaves)} slaves)")
    for note in config.timing_notes():
        typer.echo(f"{rig_file}: note: {note}")


@app.command("virtual")
def virtual_command(
        action: Annotated[Literal["up", "down"], typer.Argument(help="up: create the pair and "
                                                                "set it up; down: remove it (only "
                                                                "a pair rig made).")],
        master: Annotated[str, typer.Option(help="The master's end.")] = "ecm0",
        emulator: Annotated[str, typer.Option(help="The emulator's end.")] = "ecs0") -> None:
    """Create or remove the veth pair of the emulated segment (idempotent, root); exit 2 for a
    bad name or an interface rig did not make, which is left as it is."""
    from sim.ethercat.link import LinkError, veth_down, veth_up

    try:
        if action == "up":
            veth_up(master, emulator)
            typer.echo(f"veth {master} <-> {emulator} up")
        else:
            removed = veth_down(master)
            typer.echo(f"veth {master} removed" if removed else f"no interface {master}")
    except LinkError as exc:
        fail([f"error: {exc}"])
