"""A live-view recording read back with rerun's own reader (`rerun.chunk.RrdReader`), for the
tests of `rig.live`: entities, Scalars, text logs and the FRF plots' curves in physical units."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader

from rig.live.plot import PLOT_W, QUANTITIES

__all__ = ["curve", "read_rrd", "scalars", "texts"]


def read_rrd(path: Path) -> dict[str, list]:
    """entity path -> list of (static, record batch) of its chunks."""
    out: dict[str, list] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        out[chunk.entity_path.lstrip("/")].append((chunk.is_static, chunk.to_record_batch()))
    return out


def scalars(batches: list) -> tuple[np.ndarray, np.ndarray]:
    """Times (int ns) and values of a Scalars entity, sorted by time."""
    times = np.concatenate([b.column("time").cast("int64").to_numpy() for _, b in batches])
    values = np.concatenate([b.column("Scalars:scalars").flatten().to_numpy() for _, b in batches])
    order = np.argsort(times, kind="stable")
    return times[order], values[order]


def texts(batches: list) -> list[str]:
    """The texts of a TextLog entity, in order."""
    return [t for _, b in batches for t in b.column("TextLog:text").flatten().to_pylist()]


def curve(batches: list, quantity: str,
          band_hz: tuple[float, float] = (0.0, 10.0)) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz) and values of the line strips of an FRF plot entity (every piece, in
    order), back from plot coordinates (`rig.live.plot`) over the plot's band (Hz)."""
    points = np.array([p for _, b in batches for row in b.column("LineStrips2D:strips").to_pylist()
                       for strip in row for p in strip], dtype=float)
    f0, f1 = band_hz
    return (f0 + points[:, 0] / PLOT_W * (f1 - f0),
            -points[:, 1] / QUANTITIES[quantity].per_unit)
