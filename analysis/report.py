"""The outputs of `rig analyze`: a self-contained HTML report and a JSON summary of a `StudyResult`.

`write_html(result, path, plan, trends)`: one file that opens offline, plotly.js inlined once and
each figure an interactive plotly div (`analysis.report_figures`; zoom, cursor), each with an id
(`#error`, `#frf-<scenario>` (the primary response), `#frf-<scenario>-<response>` (each other
response channel), `#trend-<n>`, `#coherence` and `#coherence-<response>`, `#control`). Sections:
status and problems, decisions (table with units, error figure with the labelled threshold), with a
plan (`analysis.planned`) the predicted beside the measured decisions and their agreement, FRFs per
scenario (Fig. 15 of the paper: safe against damaged with the +-sigma band, low coherence shaded),
"Modal trends" (each resonance's frequency and damping ratio against Q0 and beta from
`result.modes`, then the `trends` figures, when given), coherence, control and data quality per
run, settings (the friction force used for beta), software versions, the reference run's
configuration with its paths relative to the campaign folder.

`summary(result)` (what `write_json` writes; NaN becomes null):
- `responses`: [{name, quantity, node, direction, column, si_unit, frf_unit, primary}], the
  response channels analysed (the primary: the driven point's displacement);
- `decisions`: [{scenario, level_n (N), beta, detected, detected_by, channels: [{response, error,
  threshold, detected}], correction ("sidak" or "none"), confidence, per_channel_confidence,
  per_channel_threshold}], one per damaged scenario and level across the channels
  (`analysis.decision`); `false_alarm_decisions` the same of the false-alarm splits;
- `detections`: [{scenario, level_n (N), beta, error, threshold, detected, repetitions,
  reference_repetitions, error_eq27, response}], one per damaged scenario, level and response
  channel, each against the per-channel threshold;
- `frfs`: {scenario: {level ("5" for 5 N): {frequency (Hz), magnitude (|mean|, m/N), phase (rad),
  coherence, spread (std over repetitions, in `spread_kind` units), repetitions, run_ids,
  left_out, response, unit}}} of the primary response; `frfs_by_response`: {response: the same
  of that channel, magnitude in its `unit`};
- `modes`: [{scenario, level_n (N), beta, frequency_hz, damping_ratio, frequency_sigma_hz,
  damping_sigma, method, repetitions, fit_band_hz, peak_hz, misfit, frf, response}], one per
  response channel, scenario, level and resonance in the band (`analysis.modes`);
- `false_alarm_tests`, `confusion` (null unless every scenario's truth is known), `runs` (data
  quality and campaign identity per run), `problems`, `partial`, `notes` (of runs used, e.g. of
  another campaign with --include-foreign: no partial result), `settings`, `software`, `units`;
- `plan` (null without one): {file, seeds, compared, agree, warnings, rows: [{scenario, level_n,
  beta, predicted, measured (each {error, error_eq27, detected, threshold, repetitions} or null),
  agree (null where a side is missing)}]}.
"""

from __future__ import annotations

import html
import json
import math
import os
import re
from collections.abc import Sequence
from dataclasses import asdict
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from plotly.graph_objects import Figure
from plotly.offline import get_plotlyjs

from analysis import report_figures as figures
from analysis.damage import Detection, LevelFrf
from analysis.decision import Decision
from analysis.planned import PlanComparison, decision_text, number_text
from analysis.report_cursors import CURSORS_JS
from analysis.responses import frf_unit
from analysis.study import StudyResult
from sim.schema.channels import Channel, column
from sim.schema.configfile import ConfigError, parse_data

__all__ = ["summary", "write_html", "write_json"]

UNITS = {"frequency": "Hz", "magnitude": "m/N", "phase": "rad", "level_n": "N", "beta": "1",
         "error": "1", "threshold": "1", "error_eq27": "m/N (dB for spread 'db')",
         "frequency_hz": "Hz", "damping_ratio": "1", "frequency_sigma_hz": "Hz",
         "damping_sigma": "1", "fit_band_hz": "Hz", "peak_hz": "Hz", "misfit": "1"}


def summary(result: StudyResult, plan: PlanComparison | None = None) -> dict[str, Any]:
    """The JSON summary of the module docstring (plain lists, dicts, numbers, strings)."""
    return _plain({
        "partial": result.partial,
        "problems": [str(p) for p in result.problems],
        "notes": [str(n) for n in result.notes],
        "responses": [_response_json(c, result.primary) for c in result.responses],
        "decisions": [_decision_json(d) for d in result.decisions],
        "false_alarm_decisions": [_decision_json(d) for d in result.false_alarm_decisions],
        "detections": [asdict(d) for d in result.detections],
        "false_alarm_tests": [asdict(d) for d in result.false_alarm_tests],
        "modes": [asdict(m) for m in result.modes],
        "confusion": result.confusion,
        "truth": result.truth,
        "frfs": _frfs_json(result, result.primary),
        "frfs_by_response": {c.name: _frfs_json(result, c.name) for c in result.responses},
        "runs": [_run_json(r) for r in result.runs],
        "settings": _settings(result),
        "software": result.software,
        "units": UNITS,
        "plan": None if plan is None else plan.summary(),
    })


def write_json(result: StudyResult, path: str | Path, plan: PlanComparison | None = None
               ) -> None:
    """Write `summary(result, plan)` to `path` (strict JSON)."""
    Path(path).write_text(json.dumps(summary(result, plan), indent=1, allow_nan=False) + "\n")


def _frfs_json(result: StudyResult, response: str | None) -> dict[str, Any]:
    """{scenario: {level: ...}} of one response channel (empty without it)."""
    channel = next((c for c in result.responses if c.name == response), None)
    if channel is None:
        return {}
    return {s: {f"{q:g}": _level_json(level, channel) for q, level in levels.items()}
            for s, levels in result.channel_levels[channel.name].items()}


def _level_json(level: LevelFrf, channel: Channel) -> dict[str, Any]:
    return {"frequency": level.f_hz, "magnitude": np.abs(level.mean),
            "phase": np.angle(level.mean), "coherence": level.coherence,
            "spread": level.spread, "spread_kind": level.spread_kind,
            "repetitions": level.n_used, "run_ids": list(level.run_ids),
            "left_out": [list(x) for x in level.left_out], "response": channel.name,
            "unit": frf_unit(channel)}


def _response_json(channel: Channel, primary: str | None) -> dict[str, Any]:
    return {"name": channel.name, "quantity": channel.quantity, "node": channel.node,
            "direction": channel.direction, "column": column(channel),
            "si_unit": channel.si_unit, "frf_unit": frf_unit(channel),
            "primary": channel.name == primary}


def _decision_json(d: Decision) -> dict[str, Any]:
    return {"scenario": d.scenario, "level_n": d.level_n, "beta": d.beta,
            "detected": d.detected, "detected_by": list(d.detected_by),
            "channels": [{"response": t.response, "error": t.error, "threshold": t.threshold,
                          "detected": t.detected} for t in d.tests],
            "correction": d.correction, "confidence": d.confidence,
            "per_channel_confidence": d.per_channel_confidence,
            "per_channel_threshold": d.per_channel_threshold}


def _run_json(r: Any) -> dict[str, Any]:
    return {"run_id": r.run_id, "file": str(r.path), "campaign": r.campaign or None,
            "campaign_identity": r.campaign_identity or None, "scenario": r.scenario,
            "level_n": r.level_n, "repetition": r.repetition, "status": r.status,
            "used": r.used, "left_out_reason": r.reason, "fs_hz": r.fs_hz,
            "control_max_db": r.control_max_db, "control_rms_db": r.control_rms_db,
            "lateness_p99_s": r.lateness_p99_s, "lateness_max_s": r.lateness_max_s,
            "bad_cycles": r.bad_cycles, "rows_lost": r.rows_lost,
            "mean_coherence": r.mean_coherence, "mode": r.mode}


def _settings(result: StudyResult) -> dict[str, Any]:
    first = next((r.estimate for r in result.runs if r.estimate is not None), None)
    return {"data_dir": str(result.root), "reference": result.reference,
            "band_hz": list(result.band_hz), "confidence": result.confidence,
            "threshold": result.threshold, "fs_hz": result.fs_hz,
            "correction": result.options.correction,
            "per_channel_confidence": result.per_channel_confidence,
            "per_channel_threshold": result.per_channel_threshold,
            "responses": [c.name for c in result.responses],
            "spread": result.options.spread, "sigma": result.options.sigma,
            "split": result.options.split, "friction_force_n": _friction_used(result),
            "friction_source": "--friction-force" if result.options.friction_force_n
            else "runs",
            "estimator": first.estimator if first else None,
            "nperseg": first.nperseg if first else None,
            "noverlap": first.noverlap if first else None,
            "window": first.window if first else None,
            "resolution_hz": first.fs_hz / first.nperseg if first else None}


def _friction_used(result: StudyResult) -> float | list[float] | None:
    """The friction force(s) behind beta, N: one value, the distinct ones, or None (unknown)."""
    forces = sorted({f for by_level in result.friction_force_n.values()
                     for f in by_level.values() if f is not None})
    return None if not forces else forces[0] if len(forces) == 1 else forces


def _plain(value: Any) -> Any:
    """numpy -> lists and floats, NaN/inf -> None, tuples -> lists, keys -> str."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return _plain(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# -- HTML ------------------------------------------------------------------------------------------

STYLE = """body{font-family:sans-serif;margin:2em;max-width:1200px}table{border-collapse:collapse;
font-size:0.85em}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}th{background:#eee}
td.l{text-align:left}.bad{color:#b00}.ok{color:#070}pre{background:#f6f6f6;padding:1em;
font-size:0.8em;overflow:auto}.figure{margin:0.5em 0 1.5em 0}p.help{font-size:0.85em;color:#555}"""
PLOT_CONFIG = {"scrollZoom": True, "displaylogo": False, "responsive": True,
               "toImageButtonOptions": {"format": "png", "scale": 2}}
"""plotly.js options of every figure: wheel zoom, no logo, PNG export at twice the size."""
HELP = ("Figures: drag a box to zoom (on an axis: that axis only), wheel to zoom, double-click to "
        "reset; the cursor reads every curve at its frequency; click a point to place cursor A, "
        "again for B (their readings and B - A above the figure; double-click clears them); "
        "click a legend entry to hide it.")


def write_html(result: StudyResult, path: str | Path, plan: PlanComparison | None = None,
               trends: Sequence[Figure] = ()) -> None:
    """Write the self-contained report of the module docstring to `path`."""
    Path(path).write_text(render_html(result, plan, trends), encoding="utf-8")


def render_html(result: StudyResult, plan: PlanComparison | None = None,
                trends: Sequence[Figure] = ()) -> str:
    """The report as one HTML string; `trends`: the figures of the "Modal trends" section
    (frequency and damping per level and beta), left out when empty."""
    name = _e(_shown_root(result.root))
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>rig analyze: {name}"
             f"</title><style>{STYLE}</style><script>{get_plotlyjs()}</script>"
             f"<script>{CURSORS_JS}</script></head><body>",
             f"<h1>Damage detection: {name}</h1>", _status(result),
             f"<p class='help'>{HELP}</p>", "<h2>Decisions</h2>", _decisions(result)]
    if result.detections or result.false_alarm_tests:
        predicted = [r.predicted for r in plan.rows if r.predicted] if plan else None
        parts.append(_figure(figures.error_figure(result, predicted), "error"))
    if plan is not None:
        parts += ["<h2>Predicted (rig plan) beside measured</h2>", _plan(plan)]
    parts.append("<h2>FRFs per scenario and response channel</h2>")
    for channel in result.responses:
        anchor = "" if channel.name == result.primary else f"-{channel.name}"
        for scenario in result.channel_levels[channel.name]:
            parts += [f"<h3>{_e(scenario)}: {_e(channel.name)} ({_e(channel.quantity)} at "
                      f"{_e(channel.node)} {_e(channel.direction)}, "
                      f"{_e(frf_unit(channel))})</h3>",
                      _figure(figures.frf_figure(result, scenario, channel.name),
                              f"frf-{scenario}{anchor}")]
    trends = ([figures.modes_figure(result)] if result.modes else []) + list(trends)
    if trends:
        parts += ["<h2>Modal trends</h2>",
                  *(_figure(fig, f"trend-{i}") for i, fig in enumerate(trends, start=1))]
    if result.levels:
        parts.append("<h2>Coherence per response channel</h2>")
        for channel in result.responses:
            anchor = "" if channel.name == result.primary else f"-{channel.name}"
            parts += [f"<h3>{_e(channel.name)} ({_e(channel.quantity)} at {_e(channel.node)} "
                      f"{_e(channel.direction)})</h3>",
                      _figure(figures.coherence_figure(result, channel.name),
                              f"coherence{anchor}")]
    parts += ["<h2>Control and data quality per run</h2>"]
    if any(math.isfinite(r.control_max_db) for r in result.runs):
        parts.append(_figure(figures.control_figure(result), "control"))
    parts += [_runs_table(result), "<h2>Settings</h2>", _settings_table(result),
              "<h2>Software</h2>", _pairs(result.software),
              "<h2>Configuration (reference run; paths relative to the campaign folder)</h2>",
              f"<pre>{_e(relative_paths(result.config_yaml, result.root))}</pre>",
              f"<p>Written {datetime.now(UTC).isoformat(timespec='seconds')}</p></body></html>"]
    return "\n".join(parts)


def _shown_root(root: Path) -> str:
    """The campaign folder as given, or its name when given absolute (no host paths)."""
    return root.name if root.is_absolute() else str(root)


def relative_paths(config_yaml: str, root: Path) -> str:
    """The run's configuration with each absolute path (the recorder writes them) made relative
    to the campaign folder `root`; a path that shares no folder with it keeps its name only."""
    try:
        config = parse_data(config_yaml, "config_yaml")
    except ConfigError:
        return config_yaml
    base = os.path.abspath(root)

    def relative(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: relative(v) for k, v in value.items()}
        if isinstance(value, list):
            return [relative(v) for v in value]
        if isinstance(value, str) and os.path.isabs(value) and "\n" not in value:
            if os.path.commonpath([base, value]) == os.path.sep:
                return os.path.join("...", os.path.basename(value))
            return os.path.relpath(value, base)
        return value

    if not isinstance(config, dict):
        return config_yaml
    return yaml.safe_dump(relative(config), sort_keys=False)


def _status(result: StudyResult) -> str:
    used = sum(r.used for r in result.runs)
    head = (f"<p><b class='{'bad' if result.partial else 'ok'}'>"
            f"{'PARTIAL result' if result.partial else 'Complete result'}</b>: {used} of "
            f"{len(result.runs)} runs used; reference {_e(result.reference)!s}; band "
            f"{result.band_hz[0]:g}-{result.band_hz[1]:g} Hz; z = {result.threshold:.3f} at "
            f"{100 * result.confidence:g} % confidence.</p>")
    if result.notes:
        notes = "".join(f"<li>{_e(n)}</li>" for n in result.notes)
        head += f"<p>Notes (used):</p><ul>{notes}</ul>"
    if not result.problems:
        return head
    items = "".join(f"<li>{_e(p)}</li>" for p in result.problems)
    return head + f"<p>Problems (each left out, the rest analysed):</p><ul class='bad'>{items}</ul>"


def _across(result: StudyResult, decisions: list[Decision]) -> str:
    """The decisions across the channels: which channels detected, against which threshold."""
    if not decisions:
        return ""
    head = ("<tr><th>scenario</th><th>Q0 (N)</th><th>decision</th><th>detected by (channels)</th>"
            + "".join(f"<th>eps {_e(c.name)} (1)</th>" for c in result.responses) + "</tr>")
    body = ""
    for d in decisions:
        eps = {t.response: t for t in d.tests}
        cells = "".join(
            f"<td class='{'bad' if eps[c.name].detected else ''}'>{eps[c.name].error:.3g}</td>"
            if c.name in eps else "<td>-</td>" for c in result.responses)
        body += (f"<tr><td class='l'>{_e(d.scenario)}</td><td>{d.level_n:g}</td>"
                 f"<td class='{'bad' if d.detected else 'ok'}'>"
                 f"{'DETECTED' if d.detected else 'not detected'}</td>"
                 f"<td class='l'>{_e(', '.join(d.detected_by) or '-')}</td>{cells}</tr>")
    return f"<table>{head}{body}</table>"


def _correction_text(result: StudyResult) -> str:
    m = len(result.responses)
    if result.options.correction == "none":
        return (f"<p>{m} response channel(s), each tested at {100 * result.confidence:.4g} % "
                f"(z = {result.threshold:.3f}), no correction: the family-wise false-alarm "
                f"rate is up to 1 - c^m.</p>")
    return (f"<p>{m} response channel(s); a level is DETECTED when any channel's eps exceeds "
            f"the per-channel threshold. Šidák correction: each channel at c^(1/m) = "
            f"{100 * result.per_channel_confidence:.5g} % (z = "
            f"{result.per_channel_threshold:.3f}), so that the family-wise confidence is "
            f"{100 * result.confidence:.4g} % (z = {result.threshold:.3f} for one channel)."
            f"</p>")


def _decisions(result: StudyResult) -> str:
    def rows(tests: list[Detection]) -> str:
        return "".join(
            f"<tr><td class='l'>{_e(d.scenario)}</td><td class='l'>{_e(d.response)}</td>"
            f"<td>{d.level_n:g}</td>"
            f"<td>{'-' if d.beta is None else f'{d.beta:.3g}'}</td><td>{d.error:.3g}</td>"
            f"<td>{d.threshold:.3f}</td><td class='{'bad' if d.detected else 'ok'}'>"
            f"{'DETECTED' if d.detected else 'not detected'}</td><td>{d.repetitions}</td>"
            f"<td>{d.reference_repetitions}</td><td>{d.error_eq27:.3g}</td></tr>" for d in tests)
    header = ("<tr><th>scenario</th><th>response (channel)</th><th>Q0 (N)</th>"
              "<th>beta = F / Q0 (1)</th>"
              "<th>eps, Eq. 28 (1)</th><th>threshold z (1)</th><th>decision</th><th>reps (runs)"
              f"</th><th>reference reps (runs)</th><th>band error, Eq. 27 ({_eq27_unit(result)})"
              "</th></tr>")
    out = _correction_text(result) + _across(result, result.decisions)
    out += ("<p>Per response channel:</p>"
            f"<table>{header}{rows(result.detections)}</table>") if result.detections else \
        "<p class='bad'>No decisions (see the problems above).</p>"
    if result.false_alarm_tests:
        out += ("<p>False-alarm tests: the reference's repetitions split in two "
                f"({_e(result.options.split)}); a detection here is a false alarm.</p>"
                + _across(result, result.false_alarm_decisions)
                + f"<table>{header}{rows(result.false_alarm_tests)}</table>")
    if result.confusion is not None:
        out += "<p>Against the known truth:</p>" + _pairs(result.confusion)
    return out


def _eq27_unit(result: StudyResult) -> str:
    """|X_S - X_D| is in dB for spread 'db', else in m/N."""
    return "dB" if result.options.spread == "db" else "m/N"


def _plan(plan: PlanComparison) -> str:
    """The table of predicted beside measured decisions, the agreement, the plan's warnings."""
    warnings = "".join(f"<li>{_e(w)}</li>" for w in plan.warnings)
    out = f"<ul class='bad'>{warnings}</ul>" if warnings else ""
    if not plan.rows:
        return out + f"<p>No comparison: the plan {_e(plan.path)} was not used.</p>"
    head = ("<tr><th rowspan='2'>scenario</th><th rowspan='2'>Q0 (N)</th><th rowspan='2'>beta"
            "</th><th colspan='2'>eps (Eq. 28)</th><th colspan='2'>band error, Eq. 27 (m/N)</th>"
            "<th colspan='2'>decision</th><th rowspan='2'>agree</th></tr><tr>"
            + "<th>predicted</th><th>measured</th>" * 3 + "</tr>")
    body = ""
    for r in plan.rows:
        p, m = r.predicted, r.measured
        agree = "-" if r.agree is None else "yes" if r.agree else "NO"
        cells = "".join(f"<td>{number_text(v)}</td>" for v in (
            r.beta, p and p.error, m and m.error, p and p.error_eq27, m and m.error_eq27))
        body += (f"<tr><td class='l'>{_e(r.scenario)}</td><td>{r.level_n:g}</td>{cells}"
                 + "".join(f"<td class='l {'bad' if d and d.detected else 'ok'}'>"
                           f"{decision_text(d)}</td>" for d in (p, m))
                 + f"<td class='{'bad' if r.agree is False else 'ok'}'>{agree}</td></tr>")
    return (out + f"<p>Predicted by <code>rig plan</code> ({_e(plan.path)}) from the plant model "
            f"alone (no measured run): <b>{_e(plan.agreement())}</b>.</p>"
            f"<table>{head}{body}</table>")


def _runs_table(result: StudyResult) -> str:
    header = ("<tr><th>run</th><th>file</th><th>status</th><th>used</th><th>fs (Hz)</th>"
              "<th>control max (dB)</th><th>control RMS (dB)</th><th>lateness p99 (us)</th>"
              "<th>lateness max (us)</th><th>lost frames (cycles)</th><th>rows lost (rows)</th>"
              "<th>mean coherence in band (1)</th></tr>")
    body = "".join(
        f"<tr><td class='l'>{_e(r.run_id)}</td><td class='l'>{_e(r.path)}</td>"
        f"<td class='l'>{_e(r.status)}</td><td class='l {'ok' if r.used else 'bad'}'>"
        f"{'yes' if r.used else _e(r.reason)}</td><td>{r.fs_hz:g}</td>"
        f"<td>{r.control_max_db:.2f}</td><td>{r.control_rms_db:.2f}</td>"
        f"<td>{1e6 * r.lateness_p99_s:.0f}</td><td>{1e6 * r.lateness_max_s:.0f}</td>"
        f"<td>{r.bad_cycles}</td><td>{r.rows_lost}</td><td>{r.mean_coherence:.3f}</td></tr>"
        for r in result.runs)
    return f"<table>{header}{body}</table>"


def _settings_table(result: StudyResult) -> str:
    """The settings as read by a person: units, the threshold rounded, where friction came from."""
    s = _settings(result)
    friction = s["friction_force_n"]
    forces = "unknown (pass --friction-force)" if friction is None else \
        ", ".join(f"{f:g}" for f in np.atleast_1d(friction)) + " N, from " + (
            "--friction-force" if s["friction_source"] != "runs" else "the run files")
    rows = {"campaign folder": _shown_root(result.root), "reference scenario": s["reference"],
            "analysis band (Hz)": f"{s['band_hz'][0]:g}-{s['band_hz'][1]:g}",
            "confidence (1)": f"{s['confidence']:.6g}",
            "threshold z (1)": f"{s['threshold']:.3f} (two-sided normal quantile of the "
                               f"confidence)",
            "response channels": ", ".join(s["responses"]),
            "correction across channels": f"{s['correction']}: per channel "
                                          f"{100 * s['per_channel_confidence']:.5g} %, z = "
                                          f"{s['per_channel_threshold']:.3f}",
            "friction force F for beta": forces, "sample rate (Hz)": f"{s['fs_hz']:g}",
            "spread reading": s["spread"], "sigma": s["sigma"], "false-alarm split": s["split"],
            "estimator": s["estimator"], "segment (samples)": s["nperseg"],
            "overlap (samples)": s["noverlap"], "window": s["window"],
            "resolution (Hz)": "-" if s["resolution_hz"] is None else f"{s['resolution_hz']:g}",
            "FRF shaded where coherence < (1)": f"{figures.LOW_COHERENCE:g}"}
    return _pairs(rows)


def _pairs(values: dict[str, Any]) -> str:
    rows = "".join(f"<tr><th>{_e(k)}</th><td class='l'>{_e(v)}</td></tr>"
                   for k, v in values.items())
    return f"<table>{rows}</table>"


def _figure(fig: Figure, anchor: str) -> str:
    """A plotly figure as a div drawn by the page's inlined plotly.js (no file, no network);
    `anchor` becomes its id (report.html#frf-safe), other characters than [A-Za-z0-9_-] as -."""
    anchor = re.sub(r"[^A-Za-z0-9_-]", "-", anchor)
    return (f"<div class='figure' id='{anchor}'>" + fig.to_html(
        full_html=False, include_plotlyjs=False, config=PLOT_CONFIG,
        post_script="rigCursors(document.getElementById('{plot_id}'));") + "</div>")


def _e(value: object) -> str:
    return html.escape(str(value))
