"""Exports of the FRFs and the decisions for other tools: MATLAB `.mat` (scipy.io) and CSV.

Both hold, per response channel, scenario and level, the mean FRF over the used repetitions
(complex, in the channel's FRF unit `frf_unit`: m/N for the driven point's displacement,
(m/s^2)/N for an accelerometer, `analysis.responses.frf_unit`), its coherence (1) and spread (as
`spread_kind` names it: the FRF unit or dB), the repetitions used, and the z-test decisions, each
naming its `response` channel.

- `.mat` (`write_mat`, MATLAB 5 format, readable by MATLAB, Octave and `scipy.io.loadmat`):
  `frfs`, a 1 x N cell of structs {response, frf_unit, scenario, level_n, f_hz, h, coherence,
  spread, spread_kind, repetitions}; `detections`, a 1 x M cell of structs {response, scenario,
  level_n, beta (NaN when unknown), error, threshold, detected, repetitions,
  reference_repetitions, error_eq27}; `band_hz`, `confidence`, `reference`.
- CSV (`write_csv`, one folder): `frfs.csv`, one row per response, scenario, level and frequency
  bin (`FRF_COLUMNS`; `magnitude_db` is dB re 1 `frf_unit`); `detections.csv`, one row per
  z-test (`DETECTION_COLUMNS`).
Existing files are never overwritten (`ExportError` names the file).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from analysis.damage import Detection, LevelFrf
from analysis.responses import frf_unit
from analysis.study import StudyResult

__all__ = ["DETECTION_COLUMNS", "FRF_COLUMNS", "TABLE_FILES", "ExportError", "write_csv",
           "write_mat"]

FRF_COLUMNS = ("response", "frf_unit", "scenario", "level_n", "f_hz", "h_real", "h_imag",
               "magnitude_db", "phase_deg", "coherence", "spread", "spread_kind", "repetitions")
TABLE_FILES = ("frfs.csv", "detections.csv")
"""The files `write_csv` writes into its folder."""
DETECTION_COLUMNS = ("response", "scenario", "level_n", "beta", "error", "threshold", "detected",
                     "repetitions", "reference_repetitions", "error_eq27")


class ExportError(ValueError):
    """An export that cannot be written; the message names the file."""


def _new(path: Path) -> Path:
    if path.exists():
        raise ExportError(f"{path}: expected a new file, got an existing one")
    return path


def _detection(d: Detection) -> dict[str, Any]:
    return {"response": d.response, "scenario": d.scenario, "level_n": d.level_n,
            "beta": math.nan if d.beta is None else d.beta, "error": d.error,
            "threshold": d.threshold, "detected": bool(d.detected),
            "repetitions": d.repetitions, "reference_repetitions": d.reference_repetitions,
            "error_eq27": d.error_eq27}


def _levels(result: StudyResult) -> Iterator[tuple[str, str, str, float, LevelFrf]]:
    """(response, its FRF unit, scenario, level_n (N), mean FRF) of every response channel."""
    units = {c.name: frf_unit(c) for c in result.responses}
    for response, by_scenario in result.channel_levels.items():
        for scenario, by_level in by_scenario.items():
            for level_n, lv in by_level.items():
                yield response, units[response], scenario, level_n, lv


def write_mat(path: str | Path, result: StudyResult) -> None:
    """The FRFs and decisions of `result` as a MATLAB 5 `.mat` file at the new `path`."""
    from scipy.io import savemat

    frfs = [{"response": r, "frf_unit": unit, "scenario": s, "level_n": q, "f_hz": lv.f_hz,
             "h": lv.mean, "coherence": lv.coherence, "spread": lv.spread,
             "spread_kind": lv.spread_kind, "repetitions": lv.n_used}
            for r, unit, s, q, lv in _levels(result)]
    savemat(_new(Path(path)), {
        "frfs": _cell(frfs), "detections": _cell([_detection(d) for d in result.detections]),
        "band_hz": np.asarray(result.band_hz, float), "confidence": result.confidence,
        "reference": result.reference}, do_compression=True)


def _cell(items: list[dict[str, Any]]) -> np.ndarray:
    """A 1 x N cell array of structs, as savemat writes an object array of dicts."""
    out = np.empty((1, len(items)), dtype=object)
    for i, item in enumerate(items):
        out[0, i] = item
    return out


def write_csv(folder: str | Path, result: StudyResult) -> tuple[Path, Path]:
    """`frfs.csv` and `detections.csv` of `result` in `folder` (made if needed); both new."""
    folder = Path(folder)
    frfs, detections = (_new(folder / name) for name in TABLE_FILES)
    folder.mkdir(parents=True, exist_ok=True)
    _write(frfs, FRF_COLUMNS, _frf_rows(result))
    _write(detections, DETECTION_COLUMNS, (_detection(d) for d in result.detections))
    return frfs, detections


def _frf_rows(result: StudyResult) -> Iterator[dict[str, Any]]:
    for response, unit, scenario, level_n, lv in _levels(result):
        h = np.asarray(lv.mean)
        with np.errstate(divide="ignore"):
            db = 20 * np.log10(np.abs(h))
        phase = np.degrees(np.angle(h))
        for i, f in enumerate(lv.f_hz):
            yield {"response": response, "frf_unit": unit, "scenario": scenario,
                   "level_n": level_n, "f_hz": f, "h_real": h[i].real, "h_imag": h[i].imag,
                   "magnitude_db": db[i], "phase_deg": phase[i], "coherence": lv.coherence[i],
                   "spread": lv.spread[i], "spread_kind": lv.spread_kind,
                   "repetitions": lv.n_used}


def _write(path: Path, columns: tuple[str, ...], rows: Any) -> None:
    with path.open("x", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (repr(float(v)) if isinstance(v, float | np.floating) else v)
                             for k, v in row.items()})
