"""`rig plan CAMPAIGN.yaml`: predict, before any run, the error and detection per scenario, level.

From the campaign's plant model alone (`rig.plan`: seeded open-loop runs of the simulated plant,
tested as `rig analyze` tests the measured ones). Prints one row per damaged scenario and level
and keeps the prediction as `plan.json` in the campaign folder (`--out`, default the campaign's,
as `rig acquire`), where `rig analyze` finds it and sets it beside the measurement; `--json FILE`
writes the same file elsewhere too. The runs go to local processes, or with `--cluster ADDRESS`
(or RIG_CLUSTER) to a Dask cluster's workers, which return the FRFs: this host writes plan.json.
A folder of another campaign is refused before any run.

Exit codes: 0 done, 1 an unexpected failure, 2 bad input (the campaign file, not a simulated rig,
a cluster that does not answer or whose workers have another rig).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rig.cli.common import ClusterOption, JsonOption, input_errors, task_progress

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
        out: Annotated[Path | None, typer.Option(
            "--out", help="Campaign folder to keep plan.json in (default: the file's `output`, "
                          "or out/<name>, as rig acquire).", file_okay=False,
            show_default=False)] = None,
        json: JsonOption = None,
        cluster: ClusterOption = None,
) -> None:
    """Predict eps of Eq. (28) and the decision per scenario and level from the plant model."""
    with input_errors():
        from analysis.planned import PLAN_FILE, plan_document, write_plan
        from rig.config import load_campaign
        from rig.manifest import campaign_identity, check_plan_folder
        from rig.plan import predict
        from sim.schema.executor import open_executor

        campaign = load_campaign(campaign_file)
        spec = campaign.spec
        folder = out or campaign.output
        check_plan_folder(folder, spec.name)
        with open_executor(cluster, workers) as executor:
            result = predict(campaign, seeds=seeds, executor=executor,
                             progress=task_progress("rig plan"))
        document = plan_document(
            result.detections, seeds=result.seeds, threshold=result.threshold,
            confidence=spec.analysis.confidence, band_hz=spec.analysis.band_hz, name=spec.name,
            identity=campaign_identity(spec.name, campaign.text),
            scenarios=[s.name for s in spec.scenarios], reference=spec.reference,
            levels_n=spec.levels_n)
        for path in dict.fromkeys(p.resolve() for p in [folder / PLAN_FILE, json] if p):
            write_plan(document, path)
            typer.echo(f"wrote {path}", err=True)
    typer.echo(f"predicted from {result.seeds} open-loop runs per scenario and level; "
               f"z = {result.threshold:.3f}")
    typer.echo(f"{'scenario':<16} {'Q0 N':>7} {'beta':>7} {'error m/N':>10} {'eps':>7} decision")
    for d in result.detections:
        beta = "-" if d.beta is None else f"{d.beta:.3g}"
        typer.echo(f"{d.scenario:<16} {d.level_n:7g} {beta:>7} {d.error_eq27:10.3g} "
                   f"{d.error:7.3g} {'DETECTED' if d.detected else 'not detected'}")


def register(app: typer.Typer) -> None:
    """Add `plan` to the `rig` app."""
    app.command("plan")(plan)
