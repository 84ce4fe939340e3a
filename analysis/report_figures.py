"""Figures of the analysis report, headless (matplotlib's object API, no pyplot, no display).

Each function draws one `StudyResult` view into a new `Figure`; `png_data_uri` embeds it. They only
draw what `analysis.study` computed. FRF magnitudes are in dB re 1 m/N, phases in degrees.
"""

from __future__ import annotations

import base64
import io
import math

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter
from numpy.typing import NDArray

from analysis.damage import Detection, LevelFrf
from analysis.study import StudyResult

__all__ = ["coherence_figure", "control_figure", "error_figure", "frf_figure", "modes_figure",
           "png_data_uri"]

SAFE_COLOR, DAMAGED_COLOR = "#1f77b4", "#d62728"


def png_data_uri(fig: Figure, dpi: int = 90) -> str:
    """The figure as a `data:image/png;base64,...` URI."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def db(h: NDArray[np.complex128] | NDArray[np.float64]) -> NDArray[np.float64]:
    """20 log10 |h| (dB re 1 m/N); 0 maps to -inf-free -600 dB."""
    return 20.0 * np.log10(np.maximum(np.abs(h), 1e-30))


def sigma_band_db(level: LevelFrf) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lower and upper edge of |mean| +- sigma in dB, sigma in the level's spread reading."""
    if level.spread_kind == "db":
        centre = db(level.mean)
        return centre - level.spread, centre + level.spread
    magnitude = np.abs(level.mean)
    return db(np.maximum(magnitude - level.spread, magnitude * 1e-3)), db(magnitude + level.spread)


def unwrapped_phase_deg(f_hz: np.ndarray, h: np.ndarray, anchor_hz: float) -> np.ndarray:
    """The phase of `h` unwrapped over frequency, in degrees, shifted by whole turns so that it
    lies in (-180, 180] at `anchor_hz` (the start of the analysis band): FRFs unwrapped from a
    noisy low-frequency end would otherwise differ by whole turns and not overlay."""
    phase = np.unwrap(np.angle(h))
    at = min(int(np.searchsorted(f_hz, anchor_hz)), len(phase) - 1)
    turns = np.round(phase[at] / (2 * np.pi))
    return np.degrees(phase - 2 * np.pi * turns)


def _frf_axes(mag: Axes, phase: Axes, level: LevelFrf, color: str, label: str,
              anchor_hz: float) -> None:
    lo, hi = sigma_band_db(level)
    mag.fill_between(level.f_hz, lo, hi, color=color, alpha=0.25, linewidth=0)
    mag.plot(level.f_hz, db(level.mean), color=color, label=f"{label} (n = {level.n_used})")
    phase.plot(level.f_hz, unwrapped_phase_deg(level.f_hz, level.mean, anchor_hz), color=color)


def frf_figure(result: StudyResult, scenario: str) -> Figure:
    """Per level: magnitude (dB, +-sigma band) and phase of `scenario` against the reference."""
    levels = result.levels[scenario]
    reference = result.levels.get(result.reference, {})
    fig = Figure(figsize=(10, 2.3 * len(levels) + 0.6), layout="constrained")
    axes = fig.subplots(len(levels), 2, squeeze=False, sharex=True)
    for (mag, phase), (level_n, level) in zip(axes, levels.items(), strict=True):
        if scenario != result.reference and level_n in reference:
            _frf_axes(mag, phase, reference[level_n], SAFE_COLOR, result.reference,
                      result.band_hz[0])
        _frf_axes(mag, phase, level, DAMAGED_COLOR if scenario != result.reference else SAFE_COLOR,
                  scenario, result.band_hz[0])
        for ax in (mag, phase):
            ax.axvspan(*result.band_hz, color="#eeeeee", zorder=-1)
            ax.grid(alpha=0.3)
        mag.set_ylabel(f"{level_n:g} N\n|X| (dB re 1 m/N)")
        phase.set_ylabel("phase (deg)")
        mag.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("frequency (Hz)")
    axes[-1, 1].set_xlabel("frequency (Hz)")
    fig.suptitle(f"{scenario}: FRF per level, mean +- sigma over repetitions "
                 f"(grey: analysis band {result.band_hz[0]:g}-{result.band_hz[1]:g} Hz)")
    return fig


def coherence_figure(result: StudyResult) -> Figure:
    """Mean coherence over the repetitions, one panel per scenario, one line per level."""
    fig = Figure(figsize=(10, 2.4 * len(result.levels) + 0.4), layout="constrained")
    axes = fig.subplots(len(result.levels), 1, squeeze=False, sharex=True)[:, 0]
    for ax, (scenario, levels) in zip(axes, result.levels.items(), strict=True):
        for level_n, level in levels.items():
            ax.plot(level.f_hz, level.coherence, label=f"{level_n:g} N")
        ax.axvspan(*result.band_hz, color="#eeeeee", zorder=-1)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel(f"{scenario}\ncoherence")
        ax.legend(fontsize=7, ncol=4, loc="lower right")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("frequency (Hz)")
    return fig


def error_figure(result: StudyResult, predicted: list[Detection] | None = None) -> Figure:
    """Eq. (28) error against level (N) and friction ratio beta (log axis), threshold z, decisions
    marked (filled: detected, hollow: not); false-alarm splits of the reference in grey; `predicted`
    (rig plan's tests, `analysis.planned`) as crosses on a dashed line of the scenario's colour."""
    fig = Figure(figsize=(10, 3.6), layout="constrained")
    by_level, by_beta = fig.subplots(1, 2)
    tests = result.detections + result.false_alarm_tests
    colors: dict[str, str] = {}
    for scenario in dict.fromkeys(d.scenario for d in tests):
        mine = [d for d in tests if d.scenario == scenario]
        split = scenario == result.reference
        style = {"color": "grey", "marker": "s"} if split else {"marker": "o"}
        label = f"{scenario} (false-alarm split)" if split else scenario
        for ax, x in ((by_level, [d.level_n for d in mine]),
                      (by_beta, [math.nan if d.beta is None else d.beta for d in mine])):
            (line,) = ax.plot(x, [d.error for d in mine], linestyle=":", label=label,
                              **style)  # type: ignore[arg-type]
            color = colors.setdefault(scenario, line.get_color())
            for xi, d in zip(x, mine, strict=True):
                ax.plot([xi], [d.error], linestyle="none", marker=style["marker"], markersize=8,
                        markeredgecolor=color, markerfacecolor=color if d.detected else "white")
    for scenario in dict.fromkeys(d.scenario for d in predicted or []):
        mine = sorted((d for d in predicted or [] if d.scenario == scenario),
                      key=lambda d: d.level_n)
        for ax, x in ((by_level, [d.level_n for d in mine]),
                      (by_beta, [math.nan if d.beta is None else d.beta for d in mine])):
            ax.plot(x, [d.error for d in mine], linestyle="--", marker="x", markersize=7,
                    color=colors.get(scenario), alpha=0.7, label=f"{scenario} (predicted)")
    tests = tests + list(predicted or [])
    for ax, name in ((by_level, "force level Q0 (N)"), (by_beta, "friction ratio beta = F / Q0")):
        ax.axhline(result.threshold, color="black", linestyle="--",
                   label=f"z = {result.threshold:.3f} ({100 * result.confidence:g} %)")
        ax.set_xlabel(name)
        ax.set_ylabel("error eps of Eq. (28)")
        if tests and min(d.error for d in tests) > 0:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    by_level.legend(fontsize=7)
    betas = [d.beta for d in tests if d.beta is not None]
    if betas and min(betas) > 0:
        by_beta.set_xscale("log")  # beta = F / Q0 spans a decade (1.15-15 in the paper)
    if not betas:
        by_beta.text(0.5, 0.5, "friction force unknown:\npass --friction-force", ha="center",
                     transform=by_beta.transAxes)
    return fig


def modes_figure(result: StudyResult) -> Figure:
    """Each resonance's natural frequency (Hz) and damping ratio (1) of `result.modes` against the
    level Q0 (N) and the friction ratio beta (log axis), one colour per scenario, error bars +-1
    sigma over the repetitions; hollow markers where the fit's misfit exceeds 10 % (the FRF is no
    linear mode there)."""
    fig = Figure(figsize=(10, 5.6), layout="constrained")
    axes = fig.subplots(2, 2, sharex="col")
    for i, scenario in enumerate(dict.fromkeys(m.scenario for m in result.modes)):
        mine = [m for m in result.modes if m.scenario == scenario]
        color = SAFE_COLOR if scenario == result.reference else f"C{i + 1}"
        for column, x in enumerate(([m.level_n for m in mine],
                                    [math.nan if m.beta is None else m.beta for m in mine])):
            for row, (y, err) in enumerate((
                    ([m.frequency_hz for m in mine], [m.frequency_sigma_hz for m in mine]),
                    ([m.damping_ratio for m in mine], [m.damping_sigma for m in mine]))):
                ax = axes[row, column]
                ax.errorbar(x, y, yerr=np.nan_to_num(err), linestyle="none", color=color,
                            capsize=3, label=scenario if row == column == 0 else None)
                for xi, yi, m in zip(x, y, mine, strict=True):
                    ax.plot([xi], [yi], marker="o", linestyle="none", markeredgecolor=color,
                            markerfacecolor=color if m.misfit <= 0.1 else "white")
    for column, name in enumerate(("force level Q0 (N)", "friction ratio beta = F / Q0")):
        axes[1, column].set_xlabel(name)
        axes[0, column].set_ylabel("natural frequency (Hz)")
        axes[1, column].set_ylabel("damping ratio")
        for ax in axes[:, column]:
            ax.grid(alpha=0.3)
    if any(m.beta is not None and m.beta > 0 for m in result.modes):
        axes[0, 1].set_xscale("log")
        axes[1, 1].xaxis.set_minor_formatter(NullFormatter())  # overlapping labels otherwise
    else:
        axes[0, 1].text(0.5, 0.5, "friction force unknown:\npass --friction-force", ha="center",
                        transform=axes[0, 1].transAxes)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Resonances in {result.band_hz[0]:g}-{result.band_hz[1]:g} Hz per level: "
                 "fit of the mean FRF, +-sigma over repetitions")
    return fig


def control_figure(result: StudyResult) -> Figure:
    """Control quality per run: max and RMS deviation of the force level (dB), used or not."""
    fig = Figure(figsize=(10, 3.0), layout="constrained")
    ax = fig.subplots()
    runs = [r for r in result.runs if math.isfinite(r.control_max_db)]
    x = np.arange(len(runs))
    ax.plot(x, [r.control_max_db for r in runs], "o", label="max |deviation|")
    ax.plot(x, [r.control_rms_db for r in runs], ".", label="RMS deviation")
    out = [i for i, r in enumerate(runs) if not r.used]
    ax.plot(out, [runs[i].control_max_db for i in out], "x", color="red", markersize=10,
            label="left out")
    ax.set_xticks(x, [r.run_id for r in runs], rotation=90, fontsize=5 if len(runs) > 40 else 7)
    ax.set_ylabel("force level deviation (dB)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return fig
