"""The next repetition's drive profile from one recorded run, read in blocks of rows.

`learn_from_blocks(blocks)` takes the run's rows as a sequence of blocks (`blocks()` starts a new
pass over them; the campaign reads them from the run file, `analysis.dataset.read_blocks`) and
never holds more than a block plus one tracking window of them: a run's length does not change
the memory it needs. `learn_profile` is the same on whole arrays. The rule is
`DriveProfile.learn`'s (`rig.stimulus.control`) with the zero-lag amplitude of the recorded force
(`tracked_amplitude(..., centered=True)`); rows before the phase starts rising and after it stops
(the loop's ramp to zero keeps the last stimulus values) are left out.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rig.stimulus.control import DriveProfile, LearningConfig, ProfileBins
from rig.stimulus.excitation import ExcitationError, tracked_amplitude

__all__ = ["LEARN_COLUMNS", "Block", "learn_from_blocks", "learn_profile"]

LEARN_COLUMNS = ("chirp_freq_hz", "chirp_phase_rad", "force_n", "drive_amplitude_v",
                 "target_force_n")
"""The run file's columns a block holds, in this order (`rig.loop.channels`)."""

Block = tuple[NDArray[np.float64], ...]
"""Consecutive rows of `LEARN_COLUMNS`: frequency (Hz), phase (rad), force (N), drive amplitude
(V), target force (N), one array each."""

_HALF_SPAN = math.pi   # half the centred window of `tracked_amplitude` (one period of phase)


def learn_profile(freq_hz: ArrayLike, phase_rad: ArrayLike, force_n: ArrayLike,
                  drive_amplitude_v: ArrayLike, target_force_n: ArrayLike,
                  previous: DriveProfile | None = None,
                  settings: LearningConfig | None = None) -> DriveProfile:
    """The profile learned from one run's recorded channels, given whole (one value per row)."""
    block = tuple(np.asarray(a, dtype=float) for a in (freq_hz, phase_rad, force_n,
                                                       drive_amplitude_v, target_force_n))
    shapes = {name: a.shape for name, a in zip(LEARN_COLUMNS, block, strict=True)}
    if len(set(shapes.values())) != 1 or block[0].ndim != 1:
        raise ExcitationError(f"expected 1-D arrays of one length, got shapes {shapes}")
    return learn_from_blocks(lambda: [block], previous, settings)


def learn_from_blocks(blocks: Callable[[], Iterable[Block]], previous: DriveProfile | None = None,
                      settings: LearningConfig | None = None) -> DriveProfile:
    """The profile learned from a run given as blocks of rows (module docstring); three passes:
    the rows where the phase rises, the largest target among them, then the samples."""
    begin, end = _rising_rows(blocks())
    target_max = -math.inf
    for block in _cut(blocks(), begin, end):
        if not np.all(np.isfinite(block[4])):
            target_max = math.nan   # refused by ProfileBins, naming the column
            break
        target_max = max(target_max, float(np.max(block[4])))
    bins = ProfileBins(target_max, settings)
    for f, _, _, drive, target, amplitude in _windowed(_cut(blocks(), begin, end), end - begin):
        bins.add(f, drive, target, np.where(np.isfinite(amplitude), amplitude, 0.0))
    return bins.profile(previous)


def _rising_rows(blocks: Iterable[Block]) -> tuple[int, int]:
    """(begin, end): from the row where the phase first rises to the row after its last rise;
    all rows when it never rises. A chirp from 0 Hz starts with flat-phase rows."""
    first = last = -1
    rows, before = 0, math.nan
    for block in blocks:
        ph = block[1]
        rises = np.flatnonzero(np.diff(np.concatenate(([before], ph))) > 0)
        if rises.size:
            first = rows + int(rises[0]) - 1 if first < 0 else first
            last = rows + int(rises[-1]) - 1
        rows += ph.size
        before = ph[-1] if ph.size else before
    return (first, last + 2) if first >= 0 else (0, rows)


def _cut(blocks: Iterable[Block], begin: int, end: int) -> Iterator[Block]:
    """The blocks' rows from `begin` to `end` (row indices of the whole run)."""
    row = 0
    for block in blocks:
        n = block[0].size
        lo, hi = max(begin - row, 0), min(end - row, n)
        if lo < hi:
            yield tuple(a[lo:hi] for a in block)
        row += n


def _windowed(blocks: Iterable[Block], rows: int) -> Iterator[Block]:
    """The blocks' rows (`rows` of them in all) each with the centred tracked amplitude of its
    force appended (NaN where the window leaves the record), as soon as the rows read cover its
    window: what is kept between blocks is the rows of one window."""
    kept: Block = tuple(np.empty(0) for _ in LEARN_COLUMNS)
    done, seen = 0, 0     # done: the rows of `kept` already given out
    for block in blocks:
        kept = tuple(np.concatenate((k, b)) for k, b in zip(kept, block, strict=True))
        seen += block[0].size
        ph = kept[1]
        if ph.size < 2 and seen < rows:
            continue
        amplitude = tracked_amplitude(ph, kept[2], centered=True)
        # a row is final once its window's end is inside the rows read (or all rows are read)
        ready = ph.size if seen >= rows else int(np.searchsorted(ph + _HALF_SPAN, ph[-1]))
        if ready > done:
            yield (*(k[done:ready] for k in kept), amplitude[done:ready])
            done = ready
        # keep what the windows of the rows still to come reach back to, and a row more
        nearest = ph[done] if done < ph.size else ph[-1]
        start = max(0, int(np.searchsorted(ph, nearest - _HALF_SPAN, side="right")) - 2)
        kept, done = tuple(k[start:] for k in kept), done - start
