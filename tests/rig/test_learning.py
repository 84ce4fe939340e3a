"""rig.stimulus.learning: the drive profile learned from a run read in blocks is the one learned
from the whole run, and the memory it takes does not grow with the run's length."""

from __future__ import annotations

import math
import tracemalloc
from pathlib import Path

import h5py
import numpy as np
import pytest

import analysis.dataset
from analysis.dataset import read_blocks
from rig.stimulus.control import ControlConfig, DriveProfile
from rig.stimulus.excitation import ChirpConfig, Excitation
from rig.stimulus.learning import LEARN_COLUMNS, learn_from_blocks, learn_profile
from sim.schema.runfile import FORMAT, FORMAT_VERSION

CYCLE_S = 1e-3


def _recorded(duration_s: float) -> np.ndarray:
    """Rows of `LEARN_COLUMNS` as the loop records them: a flat-phase row first (a 0 Hz start),
    the chirp on a plant whose gain dips at 3 Hz, the ramp's rows standing still last."""
    ex = Excitation(ChirpConfig(duration_s=duration_s, fade_in_s=2.0), ControlConfig(), 3.0,
                    CYCLE_S)
    rows, force = [(0.0, 0.0, 0.0, 0.0, 0.0)], 0.0
    while True:
        drive = ex.step(force)
        if ex.done:
            break
        force = 20.0 / (1 + 0.6 * math.exp(-(((ex.chirp_freq_hz - 3.0) / 0.1) ** 2))) * drive
        rows.append((ex.chirp_freq_hz, ex.chirp_phase_rad, force, ex.drive_amplitude_v,
                     ex.target_force_n))
    rows += [(*rows[-1][:2], 0.0, *rows[-1][3:])] * 200
    return np.array(rows).T


@pytest.mark.parametrize("block_rows", [2, 997, 4096, 10**9])
def test_blocks_give_the_profile_of_the_whole_run(block_rows: int) -> None:
    columns = _recorded(20.0)
    previous = DriveProfile(0.0, 0.5, (0.08,) * 30, 3.0, 1)
    whole = learn_profile(*columns, previous=previous)

    def blocks() -> list[tuple[np.ndarray, ...]]:
        return [tuple(c[i:i + block_rows] for c in columns)
                for i in range(0, columns.shape[1], block_rows)]

    blocked = learn_from_blocks(blocks, previous)
    assert (blocked.f0_hz, blocked.df_hz, blocked.repetitions) == \
        (whole.f0_hz, whole.df_hz, whole.repetitions)
    np.testing.assert_allclose(blocked.values_v_per_n, whole.values_v_per_n, rtol=1e-9)


def _long_run(path: Path, rows: int) -> Path:
    """A run file of `rows` rows (the format's header and 11 columns; 0.5-10 Hz at 1 kHz)."""
    names = [*LEARN_COLUMNS, *(f"pad{i}" for i in range(6))]
    t = np.arange(rows) * CYCLE_S
    rate = 9.5 / t[-1]
    with h5py.File(path, "w") as f:
        f.attrs["format"], f.attrs["format_version"] = FORMAT, FORMAT_VERSION
        samples = f.create_dataset("samples", (rows, len(names)), dtype="f8",
                                   chunks=(4096, len(names)))
        samples.attrs["columns"] = names
        for a in range(0, rows, 50_000):
            tt = t[a:a + 50_000]
            freq = 0.5 + rate * tt
            phase = 2 * np.pi * (0.5 * tt + 0.5 * rate * tt**2) + 1.0
            block = np.zeros((tt.size, len(names)))
            block[:, :5] = np.column_stack(
                [freq, phase, 2.0 * np.sin(phase), np.full_like(tt, 0.2), np.full_like(tt, 2.0)])
            samples[a:a + tt.size] = block
    return path


def test_the_memory_of_learning_does_not_grow_with_the_run(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    # a file read whole would take rows x 11 x 8 bytes: 8.8 MB and 35 MB here
    monkeypatch.setattr(analysis.dataset, "BLOCK_ROWS", 8192)
    peaks = {}
    for rows in (100_000, 400_000):
        path = _long_run(tmp_path / f"{rows}.h5", rows)
        tracemalloc.start()
        profile = learn_from_blocks(lambda p=path: read_blocks(p, LEARN_COLUMNS))
        peaks[rows] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert profile.v_per_n(5.0) == pytest.approx(0.1)   # 0.2 V for 2 N
    assert peaks[400_000] < 4e6 and peaks[400_000] < 1.5 * peaks[100_000], peaks
