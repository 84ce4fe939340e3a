"""The live view's streaming half: a run's rows into rerun (entity paths: `rig.live.blueprint`).

`Streamer` does all the rerun work of one run: the signals, the force amplitude against its target,
the progress and events, the live FRF (`rig.live.frf`) and, at the end, the Welch FRF (both as x-y
plots, `rig.live.plot`) and after the reference's last repetition of a level its mean. It runs in a
child process of the acquisition (`python -m rig.live.stream FD`, started by
`rig.live.view.LiveView`),
so that none of this work holds the loop's interpreter, and in process for replays.

The child reads frames from the socket FD: `o` + JSON {target, label, cycle_s, text, responses}
opens (the child answers one byte `k` once its stream is open), `r` + float64 rows (the columns of
`rig.loop.channels`, then one per response channel of the table) streams, `c` + JSON {status, text}
closes; it exits after the close or when the socket closes. A reader thread (at the acquisition's
priority) takes the frames off the socket as they come, so that the sink thread's write seldom
waits; the streaming thread (niced) takes every block that has arrived at once, and if it falls
more than `MAX_PENDING_ROWS` behind (virtual time), the oldest blocks are dropped here, counted and
said in the events, instead of the ring overtaking the sink thread.

A table's response channels (`rig.live.wire.LiveResponse`) are streamed as signals too, and their
Welch FRFs against the force and coherences drawn at the run's end.

The Welch FRF at the run's end is computed from the run's HDF5 file (`RunLabel.run_file`), which
the recorder has closed by then (`rig.loop.cycle.run_once` ends the recorder before the other
sinks): complete even when the view missed rows.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import socket
import sys
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
import rerun as rr

from analysis.damage import DamageError, combine_repetitions
from analysis.dataset import RunFileError, is_complete, read_run
from analysis.defaults import DEFAULT_RESOLUTION_HZ
from analysis.frf import FrfError, FrfEstimate, frf_with_coherence
from rig.live.blueprint import (
    TIMELINE,
    blueprint,
    entity_path,
    level_color,
    reference_path,
    response_frf_path,
    response_path,
    run_path,
)
from rig.live.frf import LiveFrf
from rig.live.plot import MAGNITUDE_OF, Frame, axes, legend, strips
from rig.live.wire import (
    FLUSH_TIMEOUT_S,
    LiveResponse,
    LiveTarget,
    RunLabel,
    reachable,
    read_frame,
)
from rig.loop.channels import CHANNELS, COLUMN

__all__ = ["CHECK_S", "MAX_PENDING_ROWS", "Streamer", "serve", "welch_frf", "welch_frfs"]

_log = logging.getLogger("rig.live")
_T, _DRIVE, _FORCE, _DISP, _FREQ, _PHASE, _TARGET, _AMP, _OK = (
    COLUMN[c] for c in ("time_s", "drive_v", "force_n", "displacement_m", "chirp_freq_hz",
                        "chirp_phase_rad", "target_force_n", "force_amplitude_n", "ok"))
CHECK_S = 1.0          # how often the hub's port is checked, s
MAX_PENDING_ROWS = 20_000  # rows received and not yet streamed beyond which the oldest are dropped


def _durations(time_s: np.ndarray) -> np.ndarray:
    """Seconds -> integer nanoseconds (rerun truncates float seconds)."""
    return np.round(np.asarray(time_s) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def _db(values: np.ndarray) -> np.ndarray:
    """20 log10 |values| (dB re 1 unit); NaN (no bar, no point) where a value is exactly 0, e.g.
    a live-FRF bin whose displacement is still below one encoder count."""
    with np.errstate(divide="ignore"):
        db = 20.0 * np.log10(np.abs(values))
    return np.where(np.isfinite(db), db, np.nan)


class Streamer:
    """Streams one run to `target`: `open(cycle_s, text)`, `consume(rows)` block by block (rows x
    channels of `rig.loop.channels`, then one column per response of `responses`),
    `close(status, text)`. Used in the live view's child process and, in process, by the replay
    of run files (`rig.live.replay`)."""

    def __init__(self, target: LiveTarget, label: RunLabel, *, frf_step_hz: float = 0.05,
                 frf_periods: int = 2, responses: tuple[LiveResponse, ...] = ()) -> None:
        self.target = target
        self.label = label
        self.responses = responses
        self.path = run_path(label.run_id)
        self.rows = 0             # rows streamed
        self.missed = 0           # rows the lossy reader did not get
        self.bad_cycles = 0
        self.muted = False        # the hub went away: nothing more is sent
        self._frf_step_hz, self._frf_periods = frf_step_hz, frf_periods
        self._stream: rr.RecordingStream | None = None
        self._cycle_s = math.nan
        self._next_row = 0
        self._next_decile = 1
        self._next_check = 0.0
        self._frf: LiveFrf | None = None
        self._frame = Frame(*label.band_hz)
        self._drawn: set[str] = set()  # the plots whose axes and legend entry are logged

    def open(self, cycle_s: float, text: str) -> None:
        """Create the stream to the hub, send the blueprint (following this run) and the start."""
        if not (math.isfinite(cycle_s) and cycle_s > 0):
            raise ValueError(f"cycle_s: expected a finite period > 0 s, got {cycle_s!r}")
        self._cycle_s = cycle_s
        self._frf = LiveFrf(cycle_s=cycle_s, step_hz=self._frf_step_hz, periods=self._frf_periods)
        if not reachable(self.target.url):  # no stream at all: it would buffer without limit
            self.muted = True
            _log.warning("live view: %s does not answer; %s is not streamed", self.target.url,
                         self.label.run_id)
            return
        stream = rr.RecordingStream(self.target.application_id,
                                    recording_id=self.target.recording_id, send_properties=False)
        stream.set_sinks(rr.GrpcSink(self.target.url))
        stream.send_blueprint(blueprint(self.label.run_id, self.responses), make_active=True,
                              make_default=True)
        self._stream = stream
        self._next_check = time.monotonic() + CHECK_S
        level = (f", level {self.label.level_index} ({self.label.level_n:g} N)"
                 if math.isfinite(self.label.level_n) else "")
        self._event(0.0, f"run {self.label.run_id} started{level}: {text}", "INFO")

    def consume(self, rows: np.ndarray) -> None:
        """Stream a block of rows (rows x channels of `rig.loop.channels`)."""
        if self._stream is None or self.muted or len(rows) == 0:
            return
        self._check_hub()
        if self.muted:
            return
        t = rows[:, _T]
        first = round(t[0] / self._cycle_s)
        if first > self._next_row:
            self.missed += first - self._next_row
            self._event(t[0], f"live view missed {first - self._next_row} rows before "
                              f"t = {t[0]:.3f} s (it fell behind; the run file has them)", "WARN")
        self._next_row = first + len(rows)
        self.rows += len(rows)
        self._signals(rows, t)
        self._faults(rows, t)
        self._progress(rows, t)
        self._live_frf(rows, t)

    def _check_hub(self) -> None:
        """About every CHECK_S: is the hub still there? If not, go quiet (rerun's client would
        buffer everything without limit)."""
        if time.monotonic() < self._next_check:
            return
        self._next_check = time.monotonic() + CHECK_S
        if not reachable(self.target.url):
            self.muted = True
            _log.warning("live view: %s no longer answers; %s is no longer streamed",
                         self.target.url, self.label.run_id)

    def close(self, status: str, text: str) -> None:
        """The run's Welch FRF (static: it stays in the FRF overlays), the end event, and the
        stream's last data (waiting at most FLUSH_TIMEOUT_S)."""
        stream = self._stream
        if stream is None:
            return
        t_end = self._next_row * self._cycle_s
        try:
            if not self.muted:
                self._welch_frf(t_end)
                level = "INFO" if status == "complete" else "ERROR"
                self._event(t_end, f"run {self.label.run_id} ended: {status} ({text})", level)
                stream.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except Exception as exc:  # the hub went away during the flush: the run is not affected
            _log.warning("live view: the end of %s was not streamed: %s", self.label.run_id, exc)
        finally:
            self._stream = None
            stream.disconnect()

    # -- what is streamed ----------------------------------------------------------------------

    def _send(self, entity: str, times: np.ndarray, columns: rr.ComponentColumnList) -> None:
        assert self._stream is not None
        self._stream.send_columns(entity_path(entity, self.label.run_id),
                                  indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                                  columns=columns)

    def _event(self, t_s: float, text: str, level: str) -> None:
        self._send("events", _durations([t_s]), rr.TextLog.columns(text=[text], level=[level]))

    def _signals(self, rows: np.ndarray, t: np.ndarray) -> None:
        """Every row of drive, force, displacement, chirp frequency; the force amplitude and its
        target in dB where they are > 0."""
        times = _durations(t)
        for entity, col in (("drive", _DRIVE), ("force", _FORCE), ("chirp_freq", _FREQ)):
            self._send(entity, times, rr.Scalars.columns(scalars=rows[:, col]))
        self._send("displacement", times, rr.Scalars.columns(scalars=rows[:, _DISP] * 1e3))
        for entity, col in (("amplitude", _AMP), ("target", _TARGET)):
            keep = rows[:, col] > 0
            if keep.any():
                self._send(entity, times[keep], rr.Scalars.columns(scalars=_db(rows[keep, col])))
        assert self._stream is not None
        for i, response in enumerate(self.responses):
            self._stream.send_columns(response_path(response.name, self.label.run_id),
                                      indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                                      columns=rr.Scalars.columns(
                                          scalars=rows[:, len(CHANNELS) + i]))

    def _faults(self, rows: np.ndarray, t: np.ndarray) -> None:
        bad = rows[:, _OK] == 0
        if bad.any():
            self.bad_cycles += int(bad.sum())
            tb = t[bad]
            self._event(tb[0], f"fault: {int(bad.sum())} cycle(s) with stale inputs (lost frame "
                               f"or WKC error) at t = {tb[0]:.3f}..{tb[-1]:.3f} s", "WARN")

    def _progress(self, rows: np.ndarray, t: np.ndarray) -> None:
        """One progress value per block; an event at every tenth of the sweep."""
        sweep = self.label.sweep_s
        if not (math.isfinite(sweep) and sweep > 0):
            return
        fraction = min(t[-1] / sweep, 1.0)
        self._send("progress", _durations(t[-1:]), rr.Scalars.columns(scalars=[fraction]))
        if fraction * 10 + 1e-9 >= self._next_decile:
            self._next_decile = math.floor(fraction * 10 + 1e-9) + 1
            self._event(t[-1], f"progress {100 * fraction:.0f} % (chirp at "
                               f"{rows[-1, _FREQ]:.2f} Hz, force amplitude "
                               f"{rows[-1, _AMP]:.3g} N of {rows[-1, _TARGET]:.3g} N)", "INFO")

    def _live_frf(self, rows: np.ndarray, t: np.ndarray) -> None:
        """New FRF points: the curve's new piece (from the last point drawn), at the time of the
        block's last row."""
        assert self._frf is not None and self._stream is not None
        added = self._frf.add(rows[:, _PHASE], rows[:, _FREQ], rows[:, _FORCE], rows[:, _DISP])
        if not added:
            return
        f_hz, h = self._frf.f_hz[-(added + 1):], self._frf.h[-(added + 1):]
        self._stream.set_time(TIMELINE, duration=_durations(t[-1:])[0])
        self._curve("live_magnitude", "magnitude_db", f_hz, _db(h), static=False)
        self._curve("live_phase", "phase_deg", f_hz, np.degrees(np.angle(h)), static=False)

    def _welch_frf(self, t_end: float) -> None:
        """The Welch FRF of the run file (`welch_frf`), whatever rows the view got; the
        reference scenario's mean after its last repetition of a level."""
        if not self.label.run_file:
            self._event(t_end, "no Welch FRF here: no run file given", "WARN")
            return
        columns = ["displacement_m", *(r.column for r in self.responses)]
        try:
            est, *others = welch_frfs(self.label.run_file, columns).values()
        except (FrfError, RunFileError, OSError) as exc:
            self._event(t_end, f"no Welch FRF for this run: {exc}", "WARN")
            return
        self._curve("welch_magnitude", "magnitude_db", est.f_hz, _db(est.h), static=True)
        self._curve("welch_phase", "phase_deg", est.f_hz, np.degrees(np.angle(est.h)),
                    static=True)
        self._curve("welch_coherence", "coherence", est.f_hz, est.coherence, static=True)
        for response, other in zip(self.responses, others, strict=True):
            self._curve(response_frf_path(response.name, "magnitude_db", self.label.run_id),
                        MAGNITUDE_OF[response.quantity], other.f_hz, _db(other.h), static=True)
            self._curve(response_frf_path(response.name, "coherence", self.label.run_id),
                        "coherence", other.f_hz, other.coherence, static=True)
        label = self.label
        if label.scenario == label.reference and label.repetition >= label.repetitions > 0:
            self._reference_mean(t_end, est)

    def _reference_mean(self, t_end: float, est: FrfEstimate) -> None:
        """The complex mean of the Welch FRFs of the level's complete reference runs (this run's
        folder, `analysis.damage.combine_repetitions`), static, wide and faint in the level's
        colour."""
        assert self._stream is not None
        here = Path(self.label.run_file)
        estimates = {here.stem: est}
        try:
            for path in sorted(here.parent.glob("rep*.h5")):
                if path != here and is_complete(path):
                    estimates[path.stem] = welch_frf(path)
            mean = combine_repetitions(estimates)
        except (FrfError, RunFileError, OSError, DamageError) as exc:
            self._event(t_end, f"no mean of the reference at this level: {exc}", "WARN")
            return
        color = (*level_color(self.label.level_index), 110)
        pieces = strips(self._frame, "magnitude_db", mean.f_hz, _db(mean.mean))
        entity = reference_path(self.label.level_index)
        self._stream.log(entity, rr.LineStrips2D(pieces, colors=[color], draw_order=10.0,
                                                 radii=rr.Radius.ui_points(3.5)), static=True)
        self._stream.log(f"{entity}/legend", legend(
            "magnitude_db", -1, f"wide: mean of {self.label.reference}", (200, 200, 200)),
            static=True)
        self._event(t_end, f"mean of {self.label.reference} at level {self.label.level_index}: "
                           f"{mean.n_used} runs", "INFO")

    def _curve(self, key: str, quantity: str, f_hz: np.ndarray, values: np.ndarray, *,
               static: bool) -> None:
        """A curve (or a new piece of one) in the run's colour, with the plot's axes and the
        run's legend entry the first time (`rig.live.plot`); `key` of `ENTITIES` or an entity
        path."""
        assert self._stream is not None
        entity = entity_path(key, self.label.run_id) if "/" not in key else key
        color = level_color(self.label.level_index)
        pieces = strips(self._frame, quantity, f_hz, values)
        if pieces:
            self._stream.log(entity, rr.LineStrips2D(pieces, colors=[color], draw_order=30.0,
                                                     radii=rr.Radius.ui_points(1.0)),
                             static=static)
        if key in self._drawn:
            return
        self._drawn.add(key)
        grid, ticks = axes(self._frame, quantity)
        self._stream.log(f"{entity}/axes/grid", grid, static=True)
        self._stream.log(f"{entity}/axes/ticks", ticks, static=True)
        level_n = f" {self.label.level_n:g} N" if math.isfinite(self.label.level_n) else ""
        self._stream.log(f"{entity}/legend", legend(
            quantity, self.label.level_index - 1, f"L{self.label.level_index}{level_n}", color),
            static=True)


def welch_frf(run_file: str | Path) -> FrfEstimate:
    """Welch H1 of a run file: force to displacement (`welch_frfs`)."""
    return welch_frfs(run_file, ["displacement_m"])["displacement_m"]


def welch_frfs(run_file: str | Path, columns: list[str]) -> dict[str, FrfEstimate]:
    """Welch H1 of a run file (`analysis.frf`): force to each of `columns` (SI) over the chirp's
    band, 0.05 Hz bins, coarser for runs shorter than 80 s so that at least 7 segments fit."""
    run = read_run(run_file)
    fs = 1.0 / run.cycle_s
    freq, force = (np.ascontiguousarray(run.column(c)) for c in ("chirp_freq_hz", "force_n"))
    responses = {c: np.ascontiguousarray(run.column(c)) for c in columns}
    del run  # the other columns: less memory at the peak of the FRF's
    if len(freq) == 0:
        raise FrfError(f"{run_file}: no rows")
    band = (max(float(freq.min()), 0.0), min(float(freq.max()), fs / 2))
    resolution_hz = max(DEFAULT_RESOLUTION_HZ, 4.0 / (len(freq) / fs))
    return {c: frf_with_coherence(force, x, fs, band_hz=band, resolution_hz=resolution_hz)
            for c, x in responses.items()}


class _Inbox:
    """Row blocks taken off the socket by a reader thread, for the streaming thread; at most
    about `max_rows` are kept (the oldest blocks are dropped), then the close message."""

    def __init__(self, max_rows: int) -> None:
        self.max_rows = max_rows
        self.closing: dict | None = None  # the close message (or EOF: incomplete)
        self._blocks: deque[np.ndarray] = deque()
        self._rows = 0
        self._ready = threading.Condition()

    def read_from(self, sock: socket.socket, width: int) -> None:
        """The reader thread: row frames (`width` columns) in until the close frame or EOF."""
        closing = {"status": "incomplete", "text": "the acquisition process closed the live view"}
        try:
            while (frame := read_frame(sock)) is not None:
                kind, payload = frame
                if kind == b"c":
                    closing = json.loads(payload)
                    break
                if kind == b"r":
                    self._put(np.frombuffer(payload).reshape(-1, width))
        except (OSError, ValueError) as exc:  # the acquisition went away mid-frame
            closing["text"] += f" ({exc})"
        finally:  # the streaming thread always gets its close
            with self._ready:
                self.closing = closing
                self._ready.notify()

    def _put(self, rows: np.ndarray) -> None:
        with self._ready:
            self._blocks.append(rows)
            self._rows += len(rows)
            while self._rows > self.max_rows and len(self._blocks) > 1:
                self._rows -= len(self._blocks.popleft())
            self._ready.notify()

    def take(self) -> np.ndarray | None:
        """Every block that has arrived, as one (waits for one); None once closed and empty."""
        with self._ready:
            while not self._blocks and self.closing is None:
                self._ready.wait()
            if not self._blocks:
                return None
            blocks, self._blocks, self._rows = list(self._blocks), deque(), 0
        return blocks[0] if len(blocks) == 1 else np.concatenate(blocks)


def serve(sock: socket.socket, *, max_pending_rows: int = MAX_PENDING_ROWS) -> None:
    """The child: the open frame, then the rows (`_Inbox`, from a reader thread) into a `Streamer`
    until the close frame or EOF. The streaming thread is niced: on a busy machine the
    acquisition's processes get the CPU first."""
    frame = read_frame(sock)
    if frame is None or frame[0] != b"o":
        return
    msg = json.loads(frame[1])
    responses = tuple(LiveResponse(**r) for r in msg.get("responses", ()))
    streamer = Streamer(LiveTarget(**msg["target"]), RunLabel(**msg["label"]),
                        responses=responses)
    inbox = _Inbox(max_pending_rows)
    reader = threading.Thread(target=inbox.read_from, args=(sock, len(CHANNELS) + len(responses)),
                              name="live-reader", daemon=True)
    reader.start()  # before os.nice: this thread keeps the acquisition's priority
    os.nice(10)     # this thread (Linux: per thread) and rerun's threads, started from it
    streamer.open(msg["cycle_s"], msg["text"])
    sock.sendall(b"k")  # ready: the acquisition's loop may start
    while (rows := inbox.take()) is not None:
        streamer.consume(rows)
    assert inbox.closing is not None
    streamer.close(inbox.closing["status"], inbox.closing["text"])
    with contextlib.suppress(OSError):  # what was streamed, for the acquisition's counts
        sock.sendall(json.dumps({"rows": streamer.rows, "missed": streamer.missed}).encode())


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    with socket.socket(fileno=int(sys.argv[1])) as child_end:
        serve(child_end)
    os._exit(0)  # do not wait for rerun's threads once the stream is flushed
