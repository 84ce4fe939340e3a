"""Exports of the FRFs and the decisions for other tools: MATLAB `.mat` (scipy.io) and CSV.

Both hold, per scenario and level, the mean FRF over the used repetitions (m/N, complex), its
coherence (1) and spread (as `spread_kind` names it: m/N or dB), the repetitions used, and the
z-test decisions; the units are in the names (CSV headers, `.mat` field names).

- `.mat` (`write_mat`, MATLAB 5 format, readable by MATLAB, Octave and `scipy.io.loadmat`):
  `frfs`, a 1 x N cell of structs {scenario, level_n, f_hz, h_m_per_n, coherence, spread,
  spread_kind, repetitions}; `detections`, a 1 x M cell of structs {scenario, level_n, beta
  (NaN when unknown), error, threshold, detected, repetitions, reference_repetitions,
  error_eq27}; `band_hz`, `confidence`, `reference`.
- CSV (`write_csv`, one folder): `frfs.csv`, one row per scenario, level and frequency bin;
  `detections.csv`, one row per z-test.
Existing files are never overwritten (`ExportError` names the file).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from analysis.damage import Detection
from analysis.study import StudyResult

__all__ = ["DETECTION_COLUMNS", "FRF_COLUMNS", "TABLE_FILES", "ExportError", "write_csv",
           "write_mat"]

FRF_COLUMNS = ("scenario", "level_n", "f_hz", "h_real_m_per_n", "h_imag_m_per_n",
               "magnitude_db_re_1m_per_n", "phase_deg", "coherence", "spread", "spread_kind",
               "repetitions")
TABLE_FILES = ("frfs.csv", "detections.csv")
"""The files `write_csv` writes into its folder."""
DETECTION_COLUMNS = ("scenario", "level_n", "beta", "error", "threshold", "detected",
                     "repetitions", "reference_repetitions", "error_eq27")


class ExportError(ValueError):
    """An export that cannot be written; the message names the file."""


def _new(path: Path) -> Path:
    if path.exists():
        raise ExportError(f"{path}: expected a new file, got an existing one")
    return path


def _detection(d: Detection) -> dict[str, Any]:
    return {"scenario": d.scenario, "level_n": d.level_n,
            "beta": math.nan if d.beta is None else d.beta, "error": d.error,
            "threshold": d.threshold, "detected": bool(d.detected),
            "repetitions": d.repetitions, "reference_repetitions": d.reference_repetitions,
            "error_eq27": d.error_eq27}


def write_mat(path: str | Path, result: StudyResult) -> None:
    """The FRFs and decisions of `result` as a MATLAB 5 `.mat` file at the new `path`."""
    from scipy.io import savemat

    frfs = [{"scenario": s, "level_n": q, "f_hz": lv.f_hz, "h_m_per_n": lv.mean,
             "coherence": lv.coherence, "spread": lv.spread, "spread_kind": lv.spread_kind,
             "repetitions": lv.n_used}
            for s, by_level in result.levels.items() for q, lv in by_level.items()]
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
    for scenario, by_level in result.levels.items():
        for level_n, lv in by_level.items():
            h = np.asarray(lv.mean)
            with np.errstate(divide="ignore"):
                db = 20 * np.log10(np.abs(h))
            phase = np.degrees(np.angle(h))
            for i, f in enumerate(lv.f_hz):
                yield {"scenario": scenario, "level_n": level_n, "f_hz": f,
                       "h_real_m_per_n": h[i].real, "h_imag_m_per_n": h[i].imag,
                       "magnitude_db_re_1m_per_n": db[i], "phase_deg": phase[i],
                       "coherence": lv.coherence[i], "spread": lv.spread[i],
                       "spread_kind": lv.spread_kind, "repetitions": lv.n_used}


def _write(path: Path, columns: tuple[str, ...], rows: Any) -> None:
    with path.open("x", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (repr(float(v)) if isinstance(v, float | np.floating) else v)
                             for k, v in row.items()})
