"""The live view's streaming half: a run's rows into rerun (entity paths: `rig.live_blueprint`).

`Streamer` does all the rerun work of one run: the signals, the force amplitude against its target,
the progress and events, the live FRF (`rig.live_frf`) and, at the end, the Welch FRF. It runs in a
child process of the acquisition (`python -m rig.live_stream FD`, started by `rig.live.LiveView`),
so that none of this work holds the loop's interpreter, and in process for replays.

The child reads frames from the socket FD: `o` + JSON {target, label, cycle_s, text} opens (the
child answers one byte `k` once its stream is open), `r` + float64 rows (the width of
`rig.channels`) streams, `c` + JSON {status, text} closes; it exits after the close or when the
socket closes.
"""

from __future__ import annotations

import json
import logging
import math
import os
import socket
import struct
import sys
import time
from dataclasses import asdict

import numpy as np
import rerun as rr

from analysis.frf import DEFAULT_RESOLUTION_HZ, FrfError, frf_with_coherence
from rig.channels import CHANNELS, COLUMN
from rig.live import LiveTarget, RunLabel, reachable
from rig.live_blueprint import TIMELINE, blueprint, entity_path, level_color, run_path
from rig.live_frf import LiveFrf

__all__ = ["CHECK_S", "FLUSH_TIMEOUT_S", "Streamer", "open_message", "read_frame", "serve",
           "write_frame"]

_log = logging.getLogger("rig.live")
_T, _DRIVE, _FORCE, _DISP, _FREQ, _PHASE, _TARGET, _AMP, _OK = (
    COLUMN[c] for c in ("time_s", "drive_v", "force_n", "displacement_m", "chirp_freq_hz",
                        "chirp_phase_rad", "target_force_n", "force_amplitude_n", "ok"))
CHECK_S = 1.0          # how often the hub's port is checked, s
FLUSH_TIMEOUT_S = 5.0  # the wait for the last data at the end of a run, s
_HEADER = struct.Struct("<cQ")  # frame kind, payload length


def write_frame(sock: socket.socket, kind: bytes, payload: bytes) -> None:
    """One frame: kind (1 byte), length (8 bytes), payload."""
    sock.sendall(_HEADER.pack(kind, len(payload)) + payload)


def read_frame(sock: socket.socket) -> tuple[bytes, bytes] | None:
    """The next frame, or None once the peer has closed."""
    head = _read_exactly(sock, _HEADER.size)
    if head is None:
        return None
    kind, size = _HEADER.unpack(head)
    payload = _read_exactly(sock, size)
    return None if payload is None else (kind, payload)


def _read_exactly(sock: socket.socket, size: int) -> bytes | None:
    parts, left = [], size
    while left:
        chunk = sock.recv(min(left, 1 << 20))
        if not chunk:
            return None
        parts.append(chunk)
        left -= len(chunk)
    return b"".join(parts)


def _durations(time_s: np.ndarray) -> np.ndarray:
    """Seconds -> integer nanoseconds (rerun truncates float seconds)."""
    return np.round(np.asarray(time_s) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def _db(values: np.ndarray) -> np.ndarray:
    """20 log10 |values| (dB re 1 unit)."""
    return 20.0 * np.log10(np.abs(values))


class Streamer:
    """Streams one run to `target`: `open(cycle_s, text)`, `consume(rows)` block by block (rows x
    channels of `rig.channels`), `close(status, text)`. Used in the live view's child process
    and, in process, by the replay of run files (`rig.live_replay`)."""

    def __init__(self, target: LiveTarget, label: RunLabel, *, frf_step_hz: float = 0.05,
                 frf_periods: int = 2) -> None:
        self.target = target
        self.label = label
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
        self._welch: list[np.ndarray] = []
        self._freq_range = (math.inf, -math.inf)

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
        stream.send_blueprint(blueprint(self.label.run_id), make_active=True, make_default=True)
        self._stream = stream
        self._next_check = time.monotonic() + CHECK_S
        level = (f", level {self.label.level_index} ({self.label.level_n:g} N)"
                 if math.isfinite(self.label.level_n) else "")
        self._event(0.0, f"run {self.label.run_id} started{level}: {text}", "INFO")

    def consume(self, rows: np.ndarray) -> None:
        """Stream a block of rows (rows x channels of `rig.channels`)."""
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
        if self.missed == 0:
            self._welch.append(rows[:, (_FORCE, _DISP)].copy())
            freq = rows[:, _FREQ]
            self._freq_range = (min(self._freq_range[0], float(freq.min())),
                                max(self._freq_range[1], float(freq.max())))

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
        for entity, col in (("drive", _DRIVE), ("force", _FORCE), ("displacement", _DISP),
                            ("chirp_freq", _FREQ)):
            self._send(entity, times, rr.Scalars.columns(scalars=rows[:, col]))
        for entity, col in (("amplitude", _AMP), ("target", _TARGET)):
            keep = rows[:, col] > 0
            if keep.any():
                self._send(entity, times[keep], rr.Scalars.columns(scalars=_db(rows[keep, col])))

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
        """New FRF points: the whole curve so far, at the time of the block's last row."""
        assert self._frf is not None and self._stream is not None
        if not self._frf.add(rows[:, _PHASE], rows[:, _FREQ], rows[:, _FORCE], rows[:, _DISP]):
            return
        self._stream.set_time(TIMELINE, duration=_durations(t[-1:])[0])
        self._bars("live_magnitude", "live_phase", None, self._frf.f_hz, self._frf.h, None,
                   static=False)

    def _welch_frf(self, t_end: float) -> None:
        """Welch H1 of the rows streamed (not if rows were missed): 0.05 Hz bins, coarser for
        runs shorter than 80 s so that at least 7 segments fit."""
        if self.missed:
            self._event(t_end, f"no Welch FRF here: the live view missed {self.missed} rows "
                               "(the run file has them all: rig analyze)", "WARN")
            return
        if not self._welch:
            return
        data = np.concatenate(self._welch)
        fs = 1.0 / self._cycle_s
        lo, hi = max(self._freq_range[0], 0.0), min(self._freq_range[1], fs / 2)
        try:
            est = frf_with_coherence(data[:, 0], data[:, 1], fs, band_hz=(lo, hi),
                                     resolution_hz=max(DEFAULT_RESOLUTION_HZ,
                                                       4.0 / (len(data) / fs)))
        except FrfError as exc:
            self._event(t_end, f"no Welch FRF for this run: {exc}", "WARN")
            return
        self._bars("welch_magnitude", "welch_phase", "welch_coherence", est.f_hz, est.h,
                   est.coherence, static=True)

    def _bars(self, magnitude: str, phase: str, coherence: str | None, f_hz: np.ndarray,
              h: np.ndarray, gamma2: np.ndarray | None, *, static: bool) -> None:
        """Magnitude (dB re 1 m/N), phase (deg) and coherence as bar charts over frequency."""
        assert self._stream is not None
        color = level_color(self.label.level_index)
        width = np.full(len(f_hz), float(np.median(np.diff(f_hz))) if len(f_hz) > 1 else 0.05)
        values = [(magnitude, _db(h)), (phase, np.degrees(np.angle(h)))]
        if coherence is not None and gamma2 is not None:
            values.append((coherence, gamma2))
        for entity, v in values:
            self._stream.log(entity_path(entity, self.label.run_id),
                             rr.BarChart(v, abscissa=f_hz, widths=width, color=color),
                             static=static)


def serve(sock: socket.socket) -> None:
    """The child's loop: frames from `sock` into a `Streamer` until the close frame."""
    streamer: Streamer | None = None
    width = len(CHANNELS)
    while (frame := read_frame(sock)) is not None:
        kind, payload = frame
        if kind == b"o":
            msg = json.loads(payload)
            streamer = Streamer(LiveTarget(**msg["target"]), RunLabel(**msg["label"]))
            streamer.open(msg["cycle_s"], msg["text"])
            sock.sendall(b"k")  # ready: the acquisition's loop may start
        elif kind == b"r" and streamer is not None:
            streamer.consume(np.frombuffer(payload).reshape(-1, width))
        elif kind == b"c" and streamer is not None:
            msg = json.loads(payload)
            streamer.close(msg["status"], msg["text"])
            return
    if streamer is not None:  # the acquisition went away without a close
        streamer.close("incomplete", "the acquisition process closed the live view")


def open_message(target: LiveTarget, label: RunLabel, cycle_s: float, text: str) -> bytes:
    """The payload of the `o` frame."""
    return json.dumps({"target": asdict(target), "label": asdict(label), "cycle_s": cycle_s,
                       "text": text}).encode()


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    os.nice(10)  # below the acquisition: on a busy machine the loop's process gets the CPU first
    with socket.socket(fileno=int(sys.argv[1])) as child_end:
        serve(child_end)
    os._exit(0)  # do not wait for rerun's threads once the stream is flushed
