"""Entity paths of the live view and the layout an operator watches (a rerun blueprint).

Every run of a campaign is a subtree of one recording (docs/live-view.md has the table):

    runs/<scenario>/<level>/<rep>/          the run (its run id, e.g. runs/safe/L3-5N/rep01)
        signals/{drive_v, force_n, displacement_m}      Scalars, every row, SI
        chirp/freq_hz                                    Scalars, Hz
        force_amplitude/{measured_db, target_db}         Scalars, dB re 1 N
        progress                                         Scalars, fraction of the sweep (1)
        events                                           TextLog
        live_frf/{magnitude_db, phase_deg}               BarChart over frequency, growing
        welch_frf/{magnitude_db, phase_deg, coherence}   BarChart over frequency, static, at end

Temporal data is on the timeline `time`: seconds since the run's start (integer nanoseconds).
"""

from __future__ import annotations

import rerun.blueprint as rrb

__all__ = ["ENTITIES", "TIMELINE", "blueprint", "level_color", "run_path"]

TIMELINE = "time"

ENTITIES: dict[str, str] = {
    "drive": "signals/drive_v",
    "force": "signals/force_n",
    "displacement": "signals/displacement_m",
    "chirp_freq": "chirp/freq_hz",
    "amplitude": "force_amplitude/measured_db",
    "target": "force_amplitude/target_db",
    "progress": "progress",
    "events": "events",
    "live_magnitude": "live_frf/magnitude_db",
    "live_phase": "live_frf/phase_deg",
    "welch_magnitude": "welch_frf/magnitude_db",
    "welch_phase": "welch_frf/phase_deg",
    "welch_coherence": "welch_frf/coherence",
}
"""Entity paths relative to a run's subtree (`run_path(run_id)`)."""

_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


def run_path(run_id: str) -> str:
    """The subtree of a run, `runs/<run_id>` (`run_id` as `safe/L3-5N/rep01`)."""
    return f"runs/{run_id.strip('/')}"


def level_color(level_index: int) -> tuple[int, int, int]:
    """The colour of a level (1-based index) in the FRF overlays; ten colours, then repeated."""
    return _PALETTE[(max(level_index, 1) - 1) % len(_PALETTE)]


def blueprint(current_run_id: str) -> rrb.Blueprint:
    """The operator's layout, following the run `current_run_id`: time series on the left, the
    events on the right, the FRFs below (this run's live FRF over every finished run's Welch FRF,
    levels in their colours)."""
    run = run_path(current_run_id)

    def series(name: str, *keys: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name, origin=run,
                                  contents=[f"+ {run}/{ENTITIES[k]}" for k in keys])

    def frf(name: str, live: str, welch: str) -> rrb.BarChartView:
        return rrb.BarChartView(name=name, origin="/", contents=[
            f"+ runs/**/{ENTITIES[welch]}", f"+ {run}/{ENTITIES[live]}"])

    signals = rrb.Vertical(series("Drive (V)", "drive"), series("Force (N)", "force"),
                           series("Displacement (m)", "displacement"), name="Signals")
    control = rrb.Vertical(series("Chirp frequency (Hz)", "chirp_freq"),
                           series("Force amplitude vs target (dB re 1 N)", "amplitude", "target"),
                           series("Progress (fraction of the sweep)", "progress"), name="Control")
    events = rrb.TextLogView(name="Events", origin=f"{run}/{ENTITIES['events']}")
    frfs = rrb.Horizontal(frf("FRF magnitude (dB re 1 m/N)", "live_magnitude", "welch_magnitude"),
                          frf("FRF phase (deg)", "live_phase", "welch_phase"), name="FRF")
    top = rrb.Horizontal(signals, control, events, column_shares=[2, 2, 1.2])
    return rrb.Blueprint(rrb.Vertical(top, frfs, row_shares=[3, 2]),
                         rrb.TimePanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         auto_views=False)
