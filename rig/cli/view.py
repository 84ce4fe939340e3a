"""`rig view RUN.h5 | CAMPAIGN_DIR`: replay recorded runs into rerun with the live view's layout.

    rig view out/demo                       a viewer with every run of the campaign
    rig view out/demo/runs/safe/L1-1N/rep01.h5 --rrd rep01.rrd      the recording, into a file
    rig view out/demo --serve --bind 0.0.0.0                        for a viewer elsewhere

Exit codes: 0 done, 2 bad input (no run file, nothing to show on, an existing --rrd file, a --bind
address that is not this host's).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from rig.cli.common import fail, input_errors, new_file

__all__ = ["view"]


def view(
        path: Annotated[Path, typer.Argument(
            metavar="RUN.h5 | CAMPAIGN_DIR", help="A run file or a campaign folder.")],
        rrd: Annotated[Path | None, typer.Option(
            "--rrd", help="Save the recording to this .rrd file (new).", dir_okay=False,
            callback=new_file)] = None,
        show: Annotated[bool | None, typer.Option(
            "--view/--no-view", help="Open a viewer (default: where one can be spawned, unless "
                                     "--rrd or --serve is given).")] = None,
        serve: Annotated[bool, typer.Option(
            "--serve", help="Serve the recording over gRPC until Ctrl-C.")] = False,
        bind: Annotated[str, typer.Option(
            "--bind", help="IP address to serve on (--serve): loopback by default; one "
                      "other hosts can reach is warned of (no authentication).")] = "127.0.0.1",
        port: Annotated[int, typer.Option("--port", help="gRPC port of the hub.")] = 9876,
) -> None:
    """Replay recorded runs into rerun: the same entities and layout as the live view."""
    from rig.live.hub import HubOptions, LiveHub, can_spawn_viewer
    from rig.live.replay import replay, replay_files

    with input_errors():
        files = replay_files(path)
        wanted_view = show if show is not None else (can_spawn_viewer() and rrd is None
                                                     and not serve)
        options = HubOptions(view=wanted_view, rrd=rrd, serve=serve, bind=bind, port=port)
        if not options.wanted:
            fail(["error: nothing to replay into: no display for a viewer here; pass --rrd FILE "
                  "or --serve"])
        with LiveHub(options) as hub:
            target = hub.start(f"replay:{path.resolve()}")
            assert target is not None
            rows = replay(files, target)
            typer.echo(f"{len(files)} run(s), {rows} rows replayed to {target.url}")
            if serve:
                typer.echo(f"serving: rerun {target.url}  (Ctrl-C to stop)")
                try:
                    while hub.server is not None and hub.server.poll() is None:
                        time.sleep(1.0)
                except KeyboardInterrupt:
                    pass
    if rrd is not None:
        typer.echo(f"recording: {rrd}")
