"""The live view: a lossy sink that streams a run into rerun (entity paths: `rig.live_blueprint`,
docs/live-view.md).

    hub = LiveHub(HubOptions(view=True, rrd=Path("campaign.rrd")))   # rig.live_hub
    target = hub.start("demo-campaign")
    view = LiveView(target, RunLabel("safe/L1-1N/rep01"))
    run_once(backend, stimulus, recorder, ..., sinks=[view])
    run_campaign(..., sinks=LiveViewFactory(target, sweep_s=202.0))

`LiveView` runs on its own `rig.sinks.SinkThread`, fed from the ring buffer by a lossy reader: the
loop never waits for it (its cost in the loop is the ring's, nothing else), and if it falls behind
it misses rows, which it says in the run's event log. Each run opens its own rerun stream (so that
worker processes can each stream their runs) with the campaign's recording id: a viewer or file
shows one recording, a subtree per run. The stream sends to one gRPC endpoint, the hub (a viewer,
a `rerun --serve-grpc` server, a `rerun --save` writer), never to an in-process buffer: rerun's
client buffers without limit while nobody listens, so the view checks the hub about once a second
and goes quiet (drops everything) once it is gone. Memory is then bounded by about a second of rows
here and by the hub's own limits there.
"""

from __future__ import annotations

import logging
import math
import socket
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING
from urllib.parse import urlparse

import numpy as np
import rerun as rr

from analysis.frf import DEFAULT_RESOLUTION_HZ, FrfError, frf_with_coherence
from rig.channels import COLUMN
from rig.live_blueprint import TIMELINE, blueprint, entity_path, level_color, run_path
from rig.live_frf import LiveFrf

if TYPE_CHECKING:
    from rig.loop import RunResult, StartRecord
    from rig.manifest import PlannedRun

__all__ = ["LiveTarget", "LiveView", "LiveViewFactory", "RunLabel", "reachable"]

_log = logging.getLogger("rig.live")
_T, _DRIVE, _FORCE, _DISP, _FREQ, _PHASE, _TARGET, _AMP, _OK = (
    COLUMN[c] for c in ("time_s", "drive_v", "force_n", "displacement_m", "chirp_freq_hz",
                        "chirp_phase_rad", "target_force_n", "force_amplitude_n", "ok"))
CHECK_S = 1.0          # how often the hub's port is checked, s
FLUSH_TIMEOUT_S = 5.0  # the wait for the last data at the end of a run, s


@dataclass(frozen=True)
class LiveTarget:
    """Where runs stream to: a rerun gRPC proxy URL (`rerun+http://HOST:PORT/proxy`), and the
    recording (one per campaign) that every run of the campaign joins. Pickles."""

    url: str
    recording_id: str
    application_id: str = "rig"


@dataclass(frozen=True)
class RunLabel:
    """What the view says about a run: its id (`safe/L1-1N/rep01`: the entity subtree), level
    (1-based index, force amplitude N) and the sweep's length (s) for the progress."""

    run_id: str
    level_index: int = 1
    level_n: float = math.nan
    sweep_s: float = math.nan


@dataclass(frozen=True)
class LiveViewFactory:
    """`rig.campaign.SinkFactory`: one `LiveView` per planned run. Pickles (worker processes)."""

    target: LiveTarget
    sweep_s: float = math.nan

    def __call__(self, run: PlannedRun) -> list[LiveView]:
        return [LiveView(self.target, RunLabel(run.run_id, run.level_index, run.level_n,
                                               self.sweep_s))]


def reachable(url: str, timeout_s: float = 0.2) -> bool:
    """True if the hub's TCP port accepts a connection."""
    parsed = urlparse(url)
    try:
        with socket.create_connection((parsed.hostname or "127.0.0.1", parsed.port or 9876),
                                      timeout=timeout_s):
            return True
    except OSError:
        return False


def _durations(time_s: np.ndarray) -> np.ndarray:
    """Seconds -> integer nanoseconds (rerun truncates float seconds)."""
    return np.round(np.asarray(time_s) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def _db(values: np.ndarray) -> np.ndarray:
    """20 log10 |values| (dB re 1 unit)."""
    return 20.0 * np.log10(np.abs(values))


class LiveView:
    """Streams one run to `target` (module docstring); a `rig.sinks.Sink` with `lossless=False`.

    `open(cycle_s, text)`, `consume(rows)`, `close(status, text)` are the same steps without the
    loop's records, for the replay of run files (`rig.live_replay`).
    """

    name = "live"
    lossless = False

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

    # -- the sink protocol --------------------------------------------------------------------

    def begin(self, start: StartRecord) -> None:
        """Open the run's stream, send the layout and the start event."""
        mode = "real time" if start.realtime else "virtual time"
        self.open(start.backend.cycle_s, f"{start.backend.kind} backend "
                                         f"({start.backend.description}), {mode}")

    def flush(self) -> None:
        """About every second: check that the hub still listens; go quiet if not."""
        if self._stream is None or self.muted or time.monotonic() < self._next_check:
            return
        self._next_check = time.monotonic() + CHECK_S
        if not reachable(self.target.url):
            self.muted = True
            _log.warning("live view: %s no longer answers; %s is no longer streamed",
                         self.target.url, self.label.run_id)

    def end(self, result: RunResult) -> None:
        """The Welch FRF, the end event (status, counts, lateness), then close the stream."""
        lat = result.lateness
        self.close(result.end_status,
                   f"{result.cycles} cycles, {result.bad_cycles} bad, lateness p99 "
                   f"{lat.p99_s * 1e6:.0f} us" + (f", sink errors {result.sink_errors}"
                                                   if result.sink_errors else ""))

    # -- the steps ------------------------------------------------------------------------------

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
        if fraction * 10 >= self._next_decile:
            self._next_decile = math.floor(fraction * 10) + 1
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
