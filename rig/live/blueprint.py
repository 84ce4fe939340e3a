"""Entity paths of the live view and the layout an operator watches (a rerun blueprint).

Every run of a campaign is in one recording (docs/live-view.md has the table):

    runs/<run id>/                      the run's own subtree (run id as safe/L3-5N/rep01)
        signals/{drive_v, force_n}                       Scalars, every row, SI
        signals/displacement_mm                          Scalars, every row, mm
        chirp/freq_hz                                    Scalars, Hz
        force_amplitude/{measured_db, target_db}         Scalars, dB re 1 N
        progress                                         Scalars, fraction of the sweep (1)
        events                                           TextLog
        responses/<channel>                              Scalars, every row, SI (a table's
                                                         response channels, `ch_<channel>`)
    frf/live/{magnitude_db, phase_deg}/<run id>          LineStrips2D, a piece per block
    frf/welch/{magnitude_db, phase_deg, coherence}/<run id>   LineStrips2D, static, at the end
        .../<run id>/axes, .../<run id>/legend           the plot's grid, ticks, legend entry
    frf/reference/magnitude_db/L<i>                      the reference scenario's mean, static
    frf/responses/<channel>/{magnitude_db, coherence}/<run id>   the response's Welch FRF, static

The FRF plots are x-y plots drawn in 2-D views (`rig.live.plot`). They are grouped by quantity, not
by run, because a view's contents select subtrees: a view shows every run of the followed run's
scenario (`frf/live/magnitude_db/<scenario>/**`, levels in their colours) and the reference's
means. Temporal data is on the timeline `time`: seconds since the run's start (integer ns); the FRF
views show the whole timeline, so a curve is there whatever the time cursor.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

from rig.live.plot import MAGNITUDE_OF, bounds
from rig.live.wire import LiveResponse

__all__ = ["ENTITIES", "TIMELINE", "blueprint", "entity_path", "level_color", "reference_path",
           "response_frf_path", "response_path", "run_path"]

TIMELINE = "time"

ENTITIES: dict[str, str] = {
    "drive": "runs/{run}/signals/drive_v",
    "force": "runs/{run}/signals/force_n",
    "displacement": "runs/{run}/signals/displacement_mm",
    "chirp_freq": "runs/{run}/chirp/freq_hz",
    "amplitude": "runs/{run}/force_amplitude/measured_db",
    "target": "runs/{run}/force_amplitude/target_db",
    "progress": "runs/{run}/progress",
    "events": "runs/{run}/events",
    "live_magnitude": "frf/live/magnitude_db/{run}",
    "live_phase": "frf/live/phase_deg/{run}",
    "welch_magnitude": "frf/welch/magnitude_db/{run}",
    "welch_phase": "frf/welch/phase_deg/{run}",
    "welch_coherence": "frf/welch/coherence/{run}",
}
"""Entity path templates; `entity_path(key, run_id)` fills in the run."""

_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


def run_path(run_id: str) -> str:
    """The subtree of a run, `runs/<run_id>` (`run_id` as `safe/L3-5N/rep01`)."""
    return f"runs/{run_id.strip('/')}"


def entity_path(key: str, run_id: str) -> str:
    """The entity path of `key` (of `ENTITIES`) for the run `run_id`."""
    return ENTITIES[key].format(run=run_id.strip("/"))


def response_path(channel: str, run_id: str) -> str:
    """The time series of the response channel `channel` in the run `run_id` (SI)."""
    return f"{run_path(run_id)}/responses/{channel}"


def response_frf_path(channel: str, plot: str, run_id: str = "") -> str:
    """The Welch FRF plot (`plot`: magnitude_db or coherence) of a response channel in the run
    `run_id` (without one: the plot's subtree)."""
    base = f"frf/responses/{channel}/{plot}"
    return f"{base}/{run_id.strip('/')}" if run_id else base


def reference_path(level_index: int) -> str:
    """The entity of the reference scenario's mean magnitude at a level (1-based index)."""
    return f"frf/reference/magnitude_db/L{level_index}"


def level_color(level_index: int) -> tuple[int, int, int]:
    """The colour of a level (1-based index) in the FRF overlays; ten colours, then repeated."""
    return _PALETTE[(max(level_index, 1) - 1) % len(_PALETTE)]


def blueprint(current_run_id: str, responses: Sequence[LiveResponse] = ()) -> rrb.Blueprint:
    """The operator's layout, following the run `current_run_id` (its name in the panels' titles):
    its time series and events on top, the FRF plots of its scenario below (levels in their
    colours, the reference's means wide and faint); with response channels, a tab per channel of
    its signal beside the driven point's and one of its Welch FRF and coherence."""
    run = run_path(current_run_id)
    scenario = current_run_id.strip("/").split("/")[0]
    whole = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.infinite())

    def series(name: str, *keys: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name, origin=run, contents=[
            f"+ {entity_path(k, current_run_id)}" for k in keys])

    def frf(name: str, key: str, reference: bool = False) -> rrb.Spatial2DView:
        base = ENTITIES[key].removesuffix("/{run}")
        return plot(name, base, base.rsplit("/", 1)[1], reference)

    def plot(name: str, base: str, quantity: str, reference: bool = False) -> rrb.Spatial2DView:
        contents = [f"+ {base}/{scenario}/**"]
        if reference:
            contents.append(f"+ {reference_path(1).rsplit('/', 1)[0]}/**")
        x_range, y_range = bounds(quantity)
        return rrb.Spatial2DView(name=f"{name} · {scenario}", origin="/", contents=contents,
                                 time_ranges=whole, visual_bounds=rrb.VisualBounds2D(
                                     x_range=x_range, y_range=y_range))

    signals = [series(f"Drive (V) · {current_run_id}", "drive"), series("Force (N)", "force"),
               series("Displacement (mm)", "displacement")]
    if responses:
        signals.append(rrb.Tabs(*(rrb.TimeSeriesView(
            name=f"{r.name} ({r.unit})", origin=run,
            contents=[f"+ {response_path(r.name, current_run_id)}"]) for r in responses),
            name="Responses"))
    control = rrb.Vertical(series(f"Chirp frequency (Hz) · {current_run_id}", "chirp_freq"),
                           series("Force amplitude vs target (dB re 1 N)", "amplitude", "target"),
                           series("Progress (fraction of the sweep)", "progress"), name="Control")
    events = rrb.TextLogView(name=f"Events · {current_run_id}",
                             origin=entity_path("events", current_run_id))
    live = rrb.Vertical(frf("Live FRF |H| (dB re 1 m/N) vs Hz", "live_magnitude", True),
                        frf("Live FRF phase (deg) vs Hz", "live_phase"), name="Live FRF")
    welch = rrb.Vertical(frf("Welch FRF |H| (dB re 1 m/N) vs Hz", "welch_magnitude", True),
                         frf("Welch coherence (1) vs Hz", "welch_coherence"), name="Welch FRF")
    frfs = [live, welch]
    if responses:
        frfs.append(rrb.Tabs(*(rrb.Vertical(
            plot(f"{r.name} |H| (dB re 1 {r.frf_unit}) vs Hz",
                 response_frf_path(r.name, "magnitude_db"), MAGNITUDE_OF[r.quantity]),
            plot(f"{r.name} coherence (1) vs Hz", response_frf_path(r.name, "coherence"),
                 "coherence"), name=r.name) for r in responses), name="Responses"))
    top = rrb.Horizontal(rrb.Vertical(*signals, name="Signals"), control, events,
                         column_shares=[2, 2, 1.2])
    bottom = rrb.Horizontal(*frfs)
    return rrb.Blueprint(rrb.Vertical(top, bottom, row_shares=[2, 3]),
                         rrb.BlueprintPanel(state="collapsed"),
                         rrb.TimePanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         auto_views=False)
