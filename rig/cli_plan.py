"""`rig plan CAMPAIGN.yaml`: predict, before any run, the error and detection per scenario, level.

From the campaign's plant model alone (`rig.plan`: seeded open-loop runs of the simulated plant,
tested as `rig analyze` tests the measured ones). Prints one row per damaged scenario and level.

Exit codes: 0 done, 1 an unexpected failure, 2 bad input (the campaign file, not a simulated rig).
"""

from __future__ import annotations

import json as json_module
from pathlib import Path
from typing import Annotated

import typer

from rig.cli_common import JsonOption, input_errors

__all__ = ["plan", "register"]


def plan(
        campaign_file: Annotated[Path, typer.Argument(
            metavar="CAMPAIGN.yaml", help="The campaign file (rig.backend: sim).",
            dir_okay=False)],
        seeds: Annotated[int, typer.Option(
            "--seeds", help="Open-loop runs per scenario and level (the predicted repetitions).")
        ] = 3,
        workers: Annotated[int | None, typer.Option(
            "--workers", help="Worker processes (default: one per core).",
            show_default=False)] = None,
        json: JsonOption = None,
) -> None:
    """Predict eps of Eq. (28) and the decision per scenario and level from the plant model."""
    with input_errors():
        from dataclasses import asdict

        from rig.config import load_campaign
        from rig.plan import predict

        result = predict(load_campaign(campaign_file), seeds=seeds, workers=workers)
    typer.echo(f"predicted from {result.seeds} open-loop runs per scenario and level; "
               f"z = {result.threshold:.3f}")
    typer.echo(f"{'scenario':<16} {'Q0 N':>7} {'beta':>7} {'error m/N':>10} {'eps':>7} decision")
    for d in result.detections:
        beta = "-" if d.beta is None else f"{d.beta:.3g}"
        typer.echo(f"{d.scenario:<16} {d.level_n:7g} {beta:>7} {d.error_eq27:10.3g} "
                   f"{d.error:7.3g} {'DETECTED' if d.detected else 'not detected'}")
    if json is not None:
        json.write_text(json_module.dumps({"seeds": result.seeds, "threshold": result.threshold,
                                           "detections": [asdict(d) for d in result.detections]},
                                          indent=1) + "\n")
        typer.echo(f"wrote {json}", err=True)


def register(app: typer.Typer) -> None:
    """Add `plan` to the `rig` app."""
    app.command("plan")(plan)
