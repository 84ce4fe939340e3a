"""Figures of the analysis report, interactive (plotly: zoom by box or wheel, pan, a cursor that
reads every curve at the pointer's frequency, double-click to reset; rendered by the plotly.js that
`analysis.report` inlines once in the page, so the report opens offline).

Each function draws one `StudyResult` view into a new `plotly.graph_objects.Figure`; they only draw
what `analysis.study` computed. FRF magnitudes are in dB re 1 unit of the response's FRF
(m/N for a displacement, (m/s)/N, (m/s^2)/N, V/N), phases in degrees. Why plotly
(sizes, build times, headless Chromium): docs/rig-analyze.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import plotly.graph_objects as go
from numpy.typing import NDArray
from plotly.subplots import make_subplots

from analysis.damage import Detection, LevelFrf
from analysis.responses import frf_unit
from analysis.study import StudyResult

__all__ = ["LOW_COHERENCE", "band_range_db", "coherence_figure", "control_figure", "db",
           "error_figure", "frf_figure", "low_coherence_spans", "modes_figure", "sigma_band_db",
           "unwrapped_phase_deg"]

SAFE_COLOR, DAMAGED_COLOR = "#1f77b4", "#d62728"
_PALETTE = (DAMAGED_COLOR, "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2")
"""The damaged scenarios' colours, in order (the reference's is SAFE_COLOR or grey)."""
LOW_COHERENCE = 0.8
"""FRF bins whose mean coherence is below this are shaded on the FRF (the estimate is noisy there;
runs are left out on their band mean, `analysis.defaults.DEFAULT_MIN_COHERENCE`)."""
LOW_COHERENCE_FILL = "rgba(255,140,0,0.22)"
OUT_OF_BAND_FILL = "rgba(128,128,128,0.12)"
TEMPLATE = "plotly_white"
ROW_PX = 260


def db(h: NDArray[np.complex128] | NDArray[np.float64]) -> NDArray[np.float64]:
    """20 log10 |h| (dB re 1 m/N); 0 maps to -600 dB."""
    return 20.0 * np.log10(np.maximum(np.abs(h), 1e-30))


def sigma_band_db(level: LevelFrf) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lower and upper edge of |mean| +- sigma in dB, sigma in the level's spread reading."""
    if level.spread_kind == "db":
        centre = db(level.mean)
        return centre - level.spread, centre + level.spread
    magnitude = np.abs(level.mean)
    return db(np.maximum(magnitude - level.spread, magnitude * 1e-3)), db(magnitude + level.spread)


def _in_band(f_hz: NDArray[np.float64], band_hz: tuple[float, float]) -> NDArray[np.bool_]:
    return (f_hz >= band_hz[0]) & (f_hz <= band_hz[1])


def unwrapped_phase_deg(f_hz: NDArray[np.float64], h: NDArray[np.complex128],
                        band_hz: tuple[float, float]) -> NDArray[np.float64]:
    """The phase of `h` in degrees, unwrapped over the bins of the analysis band only and shifted
    by whole turns into (-180, 180] at the band's first bin; NaN outside the band. Out of the band
    the chirp fades and the phase is noise: unwrapped across it, it runs over many turns."""
    inside = _in_band(f_hz, band_hz)
    out = np.full(len(f_hz), np.nan)
    if inside.any():
        phase = np.unwrap(np.angle(h[inside]))
        turns = np.ceil((phase[0] - np.pi) / (2 * np.pi))
        out[inside] = np.degrees(phase - 2 * np.pi * turns)
    return out


def band_range_db(levels: Iterable[LevelFrf], band_hz: tuple[float, float]) -> list[float]:
    """The magnitude axis's range, dB: the in-band extent of the means and their sigma bands, 8 %
    margin on each side (at least 1 dB). Out-of-band bins (-200 dB of noise at a low level) would
    squash the curves that matter."""
    values = []
    for level in levels:
        inside = _in_band(level.f_hz, band_hz)
        lo, hi = sigma_band_db(level)
        values += [db(level.mean)[inside], lo[inside], hi[inside]]
    finite = np.concatenate(values) if values else np.array([])
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return [-200.0, 0.0]
    low, high = float(finite.min()), float(finite.max())
    margin = max(0.08 * (high - low), 1.0)
    return [low - margin, high + margin]


def low_coherence_spans(f_hz: NDArray[np.float64], coherence: NDArray[np.float64],
                        threshold: float = LOW_COHERENCE) -> list[tuple[float, float]]:
    """(start, stop) in Hz of each run of consecutive bins with coherence < threshold, from half a
    bin before the first to half a bin after the last."""
    low = np.asarray(coherence) < threshold
    if not low.any():
        return []
    half = 0.5 * float(f_hz[1] - f_hz[0]) if len(f_hz) > 1 else 0.0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], low.astype(int), [0]])))
    return [(float(f_hz[a]) - half, float(f_hz[b - 1]) + half)
            for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _rect(x0: float, x1: float, axis: int, fill: str) -> dict[str, object]:
    suffix = "" if axis == 1 else str(axis)
    return {"type": "rect", "xref": f"x{suffix}", "yref": f"y{suffix} domain", "x0": x0,
            "x1": x1, "y0": 0, "y1": 1, "fillcolor": fill, "line": {"width": 0},
            "layer": "below"}


def _level_traces(level: LevelFrf, name: str, color: str, band_hz: tuple[float, float],
                  first: bool) -> tuple[list[go.Scatter], list[go.Scatter]]:
    """Magnitude traces (sigma band, mean) and the phase trace of one scenario at one level."""
    lo, hi = sigma_band_db(level)
    hover = ("%{x:.3f} Hz: %{y:.2f} dB, coherence %{customdata:.2f}<extra>" + name
             + "</extra>")
    group = {"legendgroup": name, "line": {"color": color, "width": 1.6}}
    band = {"legendgroup": name, "showlegend": False, "hoverinfo": "skip",
            "line": {"width": 0, "color": color}}
    magnitude = [
        go.Scatter(x=level.f_hz, y=lo, mode="lines", **band),
        go.Scatter(x=level.f_hz, y=hi, mode="lines", fill="tonexty", opacity=0.3,
                   fillcolor=color, **band),
        go.Scatter(x=level.f_hz, y=db(level.mean), mode="lines", customdata=level.coherence,
                   name=f"{name} (mean +- sigma)", showlegend=first, hovertemplate=hover,
                   **group)]
    phase = [go.Scatter(x=level.f_hz, y=unwrapped_phase_deg(level.f_hz, level.mean, band_hz),
                        mode="lines", name=name, showlegend=False, customdata=level.coherence,
                        hovertemplate=hover.replace("dB", "deg"), **group)]
    return magnitude, phase


def frf_figure(result: StudyResult, scenario: str, response: str | None = None) -> go.Figure:
    """Per level (one row each): magnitude (dB, +-sigma band over the repetitions) and phase
    (unwrapped in the band) of `scenario` against the reference at the same level, of the
    response channel `response` (default the primary); the y range from the band, bins of low
    coherence (either curve) shaded orange, out-of-band grey."""
    response = response or result.primary or ""
    channel = next(c for c in result.responses if c.name == response)
    by_scenario = result.channel_levels[response]
    levels = by_scenario[scenario]
    reference = by_scenario.get(result.reference, {}) if scenario != result.reference else {}
    band = result.band_hz
    fig = make_subplots(rows=len(levels), cols=2, shared_xaxes="all", vertical_spacing=0.12 /
                        len(levels), horizontal_spacing=0.08)
    traces, rows, cols, shapes = [], [], [], []
    for row, (level_n, level) in enumerate(levels.items(), start=1):
        shown = [(reference[level_n], result.reference, SAFE_COLOR)] if level_n in reference \
            else []
        shown.append((level, scenario, SAFE_COLOR if scenario == result.reference
                      else DAMAGED_COLOR))
        for frf, name, color in shown:
            magnitude, phase = _level_traces(frf, name, color, band, row == 1)
            traces += magnitude + phase
            rows += [row] * 4
            cols += [1, 1, 1, 2]
        coherence = np.min([frf.coherence for frf, _, _ in shown], axis=0)
        f = level.f_hz
        for col in (1, 2):
            axis = 2 * (row - 1) + col
            shapes += [_rect(a, b, axis, LOW_COHERENCE_FILL)
                       for a, b in low_coherence_spans(f, coherence)]
            shapes += [_rect(float(f[0]), band[0], axis, OUT_OF_BAND_FILL),
                       _rect(band[1], float(f[-1]), axis, OUT_OF_BAND_FILL)]
        fig.update_yaxes(title_text=f"<b>{level_n:g} N</b><br>|H| (dB re 1 {frf_unit(channel)})",
                         range=band_range_db([frf for frf, _, _ in shown], band), row=row, col=1)
        fig.update_yaxes(title_text="phase (deg)", row=row, col=2)
    traces.append(go.Scatter(x=[None], y=[None], mode="markers", name=f"coherence < "
                             f"{LOW_COHERENCE:g}", marker={"symbol": "square", "size": 12,
                                                           "color": LOW_COHERENCE_FILL}))
    rows.append(1)
    cols.append(1)
    fig.add_traces(traces, rows=rows, cols=cols)
    fig.update_xaxes(showspikes=True, spikemode="across", spikethickness=1, spikedash="dot",
                     spikecolor="#444")
    for col in (1, 2):
        fig.update_xaxes(title_text="frequency (Hz)", row=len(levels), col=col)
    fig.update_layout(
        shapes=shapes, template=TEMPLATE, height=ROW_PX * len(levels) + 140, hovermode="x",
        margin={"t": 70, "b": 50, "l": 70, "r": 20},
        legend={"orientation": "h", "yanchor": "bottom", "y": 1.0, "x": 0},
        title={"text": f"{scenario}, {response} ({channel.quantity} at {channel.node} "
                       f"{channel.direction}): FRF per level, mean +- sigma over the repetitions "
                       f"(grey: outside the analysis band {band[0]:g}-{band[1]:g} Hz)",
               "font": {"size": 14}, "y": 0.995, "yanchor": "top"})
    return fig


def coherence_figure(result: StudyResult, response: str | None = None) -> go.Figure:
    """Mean coherence over the repetitions of a response channel (default: the primary), one
    panel per scenario, one line per level; the shading limit of the FRF figures dashed."""
    levels = result.channel_levels.get(response, {}) if response else result.levels
    scenarios = list(levels)
    fig = make_subplots(rows=len(scenarios), cols=1, shared_xaxes="all",
                        vertical_spacing=0.25 / max(len(scenarios), 1))
    for row, scenario in enumerate(scenarios, start=1):
        for level_n, level in levels[scenario].items():
            fig.add_trace(go.Scatter(
                x=level.f_hz, y=level.coherence, mode="lines", name=f"{scenario} {level_n:g} N",
                hovertemplate="%{x:.3f} Hz: %{y:.3f}"), row=row, col=1)
        fig.add_hline(LOW_COHERENCE, line_dash="dash", line_color="#c60", row=row, col=1,
                      annotation_text=f"FRF shading below {LOW_COHERENCE:g}",
                      annotation_position="bottom left")
        fig.update_yaxes(title_text=f"{scenario}<br>coherence (1)", range=[0, 1.05], row=row,
                         col=1)
    fig.update_xaxes(title_text="frequency (Hz)", row=len(scenarios), col=1)
    fig.update_xaxes(showspikes=True, spikemode="across", spikethickness=1)
    fig.update_layout(template=TEMPLATE, height=220 * len(scenarios) + 100, hovermode="x",
                      margin={"t": 30, "b": 50})
    return fig


def _threshold_text(result: StudyResult) -> str:
    if len(result.responses) <= 1:
        return f"threshold z = {result.threshold:.2f} ({100 * result.confidence:.4g} % confidence)"
    return (f"per-channel threshold z = {result.per_channel_threshold:.2f} "
            f"({100 * result.per_channel_confidence:.4g} % per channel, {result.options.correction}"
            f": {100 * result.confidence:.4g} % over {len(result.responses)} channels)")


def _beta_ticks(tests: Sequence[Detection]) -> dict[str, object]:
    """Tick labels at the campaign's betas only (a log axis's minor labels overlap)."""
    betas = sorted({round(d.beta, 12) for d in tests if d.beta is not None and d.beta > 0})
    if len(betas) > 12:
        betas = betas[:: math.ceil(len(betas) / 12)]
    return {"tickvals": betas, "ticktext": [f"{b:.3g}" for b in betas]}


def error_figure(result: StudyResult, predicted: list[Detection] | None = None) -> go.Figure:
    """Eq. (28) error against level (N) and friction ratio beta (log axis), the threshold z as a
    labelled line, decisions marked (filled: detected, hollow: not); false-alarm splits of the
    reference in grey squares; `predicted` (rig plan's tests, `analysis.planned`) as crosses on a
    dashed line of the scenario's colour."""
    fig = make_subplots(rows=1, cols=2, horizontal_spacing=0.1)
    tests = result.detections + result.false_alarm_tests
    colors = {s: "grey" if s == result.reference else _PALETTE[i % len(_PALETTE)]
              for i, s in enumerate(dict.fromkeys(d.scenario for d in tests + (predicted or [])))}

    def series(mine: list[Detection], name: str, symbol: str, dash: str, hollow: bool,
               first: bool) -> list[tuple[go.Scatter, int]]:
        out = []
        for col, x in ((1, [d.level_n for d in mine]),
                       (2, [math.nan if d.beta is None else d.beta for d in mine])):
            symbols = [symbol if d.detected or not hollow else f"{symbol}-open" for d in mine]
            out.append((go.Scatter(
                x=x, y=[d.error for d in mine], mode="lines+markers", name=name,
                legendgroup=name, showlegend=first and col == 1,
                line={"dash": dash, "color": colors[mine[0].scenario], "width": 1.2},
                marker={"symbol": symbols, "size": 10, "color": colors[mine[0].scenario],
                        "line": {"width": 2, "color": colors[mine[0].scenario]}},
                customdata=[[d.level_n, d.beta or math.nan, "DETECTED" if d.detected else
                             "not detected"] for d in mine],
                hovertemplate="Q0 %{customdata[0]:g} N, beta %{customdata[1]:.3g}: eps "
                              "%{y:.3g}, %{customdata[2]}<extra>" + name + "</extra>"), col))
        return out

    drawn = []
    several = len(result.responses) > 1
    for scenario, response in dict.fromkeys((d.scenario, d.response) for d in tests):
        split = scenario == result.reference
        mine = sorted((d for d in tests if (d.scenario, d.response) == (scenario, response)),
                      key=lambda d: d.level_n)
        name = f"{scenario}, {response}" if several else scenario
        drawn += series(mine, f"{name} (false-alarm split)" if split else name,
                        "square" if split else "circle", "dot", True, True)
    for scenario in dict.fromkeys(d.scenario for d in predicted or []):
        mine = sorted((d for d in predicted or [] if d.scenario == scenario),
                      key=lambda d: d.level_n)
        drawn += series(mine, f"{scenario} (predicted)", "x", "dash", False, True)
    for trace, col in drawn:
        fig.add_trace(trace, row=1, col=col)
    every = tests + list(predicted or [])
    log_y = bool(every) and min(d.error for d in every) > 0
    for col in (1, 2):
        fig.add_hline(result.per_channel_threshold, line_dash="dash", line_color="black", row=1,
                      col=col,
                      annotation_text=_threshold_text(result), annotation_position="top left")
        fig.update_yaxes(title_text="error eps of Eq. (28) (1)", type="log" if log_y else None,
                         row=1, col=col)
    fig.update_xaxes(title_text="force level Q0 (N)", row=1, col=1)
    if any(d.beta for d in every):
        fig.update_xaxes(title_text="friction ratio beta = F / Q0 (1)", type="log", row=1, col=2,
                         **_beta_ticks(every))
    else:
        fig.add_annotation(text="friction force unknown: pass --friction-force", row=1, col=2,
                           x=0.5, y=0.5, xref="x2 domain", yref="y2 domain", showarrow=False)
    fig.update_layout(template=TEMPLATE, height=420, hovermode="closest",
                      margin={"t": 30, "b": 50}, legend={"orientation": "h", "y": -0.2})
    return fig


def modes_figure(result: StudyResult) -> go.Figure:
    """Each resonance's natural frequency (Hz) and damping ratio (1) of `result.modes` against the
    level Q0 (N) and the friction ratio beta (log axis), one colour per scenario, error bars +-1
    sigma over the repetitions; hollow markers where the fit's misfit exceeds 10 % (the FRF is no
    linear mode there)."""
    fig = make_subplots(rows=2, cols=2, shared_xaxes="columns", vertical_spacing=0.08,
                        horizontal_spacing=0.1)
    scenarios = list(dict.fromkeys(m.scenario for m in result.modes))
    others = iter(_PALETTE)
    for scenario in scenarios:
        mine = [m for m in result.modes if m.scenario == scenario]
        color = SAFE_COLOR if scenario == result.reference else next(others, DAMAGED_COLOR)
        fill = [color if m.misfit <= 0.1 else "white" for m in mine]
        x_by_col = ([m.level_n for m in mine], [m.beta if m.beta else None for m in mine])
        for col, x in enumerate(x_by_col, start=1):
            for row, (y, err, unit) in enumerate((
                    ([m.frequency_hz for m in mine], [m.frequency_sigma_hz for m in mine], "Hz"),
                    ([m.damping_ratio for m in mine], [m.damping_sigma for m in mine], "")),
                    start=1):
                fig.add_trace(go.Scatter(
                    x=x, y=y, mode="markers", name=scenario, legendgroup=scenario,
                    showlegend=row == col == 1,
                    error_y={"type": "data", "array": np.nan_to_num(err), "visible": True},
                    marker={"color": fill, "line": {"color": color, "width": 1.5}, "size": 8},
                    customdata=[[m.peak_hz, m.misfit] for m in mine],
                    hovertemplate=(f"%{{x:.3g}}: %{{y:.4g}} {unit}, peak %{{customdata[0]:.3f}}"
                                   f" Hz, misfit %{{customdata[1]:.2f}}<extra>{scenario}</extra>")),
                    row=row, col=col)
    fig.update_xaxes(title_text="force level Q0 (N)", row=2, col=1)
    fig.update_xaxes(title_text="friction ratio beta = F / Q0", type="log", row=2, col=2)
    fig.update_xaxes(type="log", row=1, col=2)
    for col in (1, 2):
        fig.update_yaxes(title_text="natural frequency (Hz)", row=1, col=col)
        fig.update_yaxes(title_text="damping ratio", row=2, col=col)
    fig.update_layout(template=TEMPLATE, height=2 * ROW_PX + 80,
                      title=f"Resonances in {result.band_hz[0]:g}-{result.band_hz[1]:g} Hz per "
                            f"level: fit of the mean FRF, +-sigma over repetitions")
    return fig


def control_figure(result: StudyResult) -> go.Figure:
    """Control quality per run (path order): max and RMS deviation of the force level (dB), runs
    left out crossed; the run's name at the cursor."""
    runs = [r for r in result.runs if math.isfinite(r.control_max_db)]
    names = [r.run_id for r in runs]
    out = [i for i, r in enumerate(runs) if not r.used]
    fig = go.Figure([
        go.Scatter(x=list(range(len(runs))), y=[r.control_max_db for r in runs], mode="markers",
                   name="max |deviation|", text=names,
                   hovertemplate="%{text}: %{y:.2f} dB max<extra></extra>"),
        go.Scatter(x=list(range(len(runs))), y=[r.control_rms_db for r in runs],
                   mode="markers", name="RMS deviation", text=names, marker={"size": 5},
                   hovertemplate="%{text}: %{y:.2f} dB RMS<extra></extra>"),
        go.Scatter(x=out, y=[runs[i].control_max_db for i in out], mode="markers",
                   name="left out", text=[names[i] for i in out],
                   marker={"symbol": "x", "size": 12, "color": "red"},
                   hovertemplate="%{text}: left out<extra></extra>")])
    ticks = {"tickvals": list(range(len(runs))), "ticktext": names, "tickangle": 90} \
        if len(runs) <= 40 else {}
    fig.update_xaxes(title_text="run (in path order; name at the cursor)", **ticks)
    fig.update_yaxes(title_text="force level deviation (dB)")
    fig.update_layout(template=TEMPLATE, height=380, hovermode="closest",
                      margin={"t": 30, "b": 50})
    return fig
