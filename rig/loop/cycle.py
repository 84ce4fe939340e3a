"""The cyclic loop: one thread owns the cycle, as in SOEM's simple_test.c.

    info = backend.open(); one priming exchange at 0 V (not recorded)
    per cycle k: wait for the deadline (real time only)
                 sample = backend.exchange(drive_k)            drive_0 = 0 V
                 row k -> ring buffer                          (no allocation, logging or I/O)
                 checks: bad cycles, force, displacement, ring, stop requests, stimulus done
                 drive_{k+1} = stimulus.step(sample.force_n)   checks: drive, drive slew
    any stop:    the drive ramps linearly from its last value to 0 V over `ramp_s` (longer if the
                 slew limit needs it), still exchanged and recorded; then `backend.close()`.

Row k (the columns of `rig.loop.channels`): time k x period; the drive sent in cycle k; that cycle's
force, displacement and `ok`; the stimulus state read *before* the step of cycle k, i.e. the state
that produced drive_k (chirp frequency and phase belong to the drive in the same row); lateness of
the cycle (0 in virtual time). During the ramp the stimulus is no longer stepped and its columns
keep their last values; `RunResult.ramp_start_cycle` is the first row of the ramp.

`run_once(backend, stimulus, recorder, limits=..., realtime=..., ramp_s=...)` runs one run: it
opens the backend, begins the sinks (the recorder writes its start record), runs the loop on its own
thread and the sinks on theirs, turns Ctrl-C, SIGTERM and SIGHUP (when called from the main thread,
`rig.loop.signals`) into a stop request, and after the loop ends drains and ends every sink. Every
exit - the stimulus done, a limit, `stop` set, a stop signal, a backend fault, a sink failure (a
full disk), the ring running full in real time - ends in the same way and is reported in
`RunResult.status`/`reason` and in the run file.
Only failures before the first cycle (the backend does not open, a sink cannot begin) raise.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Protocol, runtime_checkable

from rig.backends.base import Backend, BackendError, CountsBus
from rig.loop.channel_levels import ChannelLevels
from rig.loop.channels import CHANNELS, COLUMN, run_columns
from rig.loop.limits import Limits
from rig.loop.ring import RingBuffer
from rig.loop.signals import StopSignals, catching, stop_reason
from rig.loop.sinks import Cause, RunResult, Sink, SinkThread, StartRecord, describe_error
from rig.loop.timing import (
    LOOP_PRIORITY,
    LatenessHistogram,
    Pacer,
    ThreadSetup,
    VirtualPacer,
    frozen_gc,
    loop_cpu,
    realtime_thread,
)
from sim.schema.channels import DEFAULT_TABLE
from sim.schema.channels import Channel as TableChannel

__all__ = ["LoopError", "ReportsControlQuality", "RunResult", "StartRecord", "Stimulus", "Stop",
           "run_once"]

LOOP_COLUMNS = ("time_s", "drive_v", "force_n", "displacement_m", "chirp_freq_hz",
                "chirp_phase_rad", "target_force_n", "force_amplitude_n", "drive_amplitude_v",
                "lateness_s", "ok")
"""The channels the loop fills, each once per cycle: all of `rig.loop.channels` (a test checks)."""

RING_S = 8.0              # the ring holds 8 s of rows beyond the ramp's reserve
_WINDOW_FRACTION = 0.4    # a sink's block of work needs 40 % of a period of loop sleep
_BLOCK_ROWS_REALTIME = 500
_BLOCK_ROWS_VIRTUAL = 8192


class LoopError(ValueError):
    """A parameter of `run_once` is out of range."""


class Stimulus(Protocol):
    """What the loop needs from the excitation (`rig.stimulus.excitation.Excitation` is one)."""

    chirp_freq_hz: float
    chirp_phase_rad: float
    target_force_n: float
    force_amplitude_n: float
    drive_amplitude_v: float
    done: bool

    def step(self, force_n: float) -> float:
        """Take this cycle's measured force (N); return the next cycle's drive (V)."""
        ...


@runtime_checkable
class ReportsControlQuality(Protocol):
    """A stimulus that says how well it held the force amplitude (it goes into the stop record)."""

    def control_quality_db(self) -> tuple[float, float]:
        """(max |deviation|, RMS deviation) of the force amplitude from target over the band, dB."""
        ...


class Stop(Protocol):
    """A stop from outside the run, polled every cycle: a `threading.Event` (reason `stop
    requested`, cause `stopped`) or a `rig.loop.signals.StopSignals` (its signal's reason)."""

    def is_set(self) -> bool:
        """Whether the run is to stop."""
        ...


def _stop_reason(stop: Stop) -> tuple[str, Cause]:
    """The reason and cause of a run stopped by `stop`."""
    return stop.reason if isinstance(stop, StopSignals) else ("stop requested", Cause.STOPPED)


class _StopRequest:
    """The first reason to stop and its cause, from any thread; `reason` is polled by the loop
    every cycle."""

    def __init__(self) -> None:
        self.reason: str | None = None
        self.cause = Cause.COMPLETE
        self.complete = False
        self._lock = threading.RLock()  # re-entrant: the SIGINT handler may interrupt its holder

    def finish(self) -> None:
        """The stimulus is done."""
        with self._lock:
            if self.reason is None:
                self.reason, self.complete = "", True

    def abort(self, reason: str, cause: Cause) -> None:
        """Stop for `reason` unless a stop is already under way."""
        with self._lock:
            if self.reason is None:
                self.reason, self.cause = reason, cause

    def fail(self, reason: str, cause: Cause) -> None:
        """A failure: like `abort`, and it also turns a complete run into an aborted one."""
        with self._lock:
            if self.reason is None or self.complete:
                self.reason, self.cause, self.complete = reason, cause, False

    def sink_failed(self, reason: str) -> None:
        """A sink thread's failure (`SinkThread`'s callback)."""
        self.fail(reason, Cause.SINK)


def ramp_cycles(drive_v: float, ramp_s: float, period_s: float, max_slew_v_per_s: float) -> int:
    """Cycles of the ramp from `drive_v` to 0 V: `ramp_s`, or longer to keep within the slew."""
    by_time = math.ceil(ramp_s / period_s - 1e-9)
    by_slew = math.ceil(abs(drive_v) / (max_slew_v_per_s * period_s) - 1e-9)
    return max(by_time, by_slew, 0)


class _Loop:
    """The loop thread's state and counts; `run()` is the thread."""

    def __init__(self, backend: Backend, stimulus: Stimulus, ring: RingBuffer,
                 pacer: Pacer | VirtualPacer, request: _StopRequest, stop: Stop | None,
                 *, limits: Limits, period_s: float, ramp_s: float, realtime: bool,
                 levels: ChannelLevels) -> None:
        self.backend, self.stimulus, self.ring, self.pacer = backend, stimulus, ring, pacer
        self.levels = levels
        self.request, self.stop, self.limits = request, stop, limits
        self.period_s, self.ramp_s, self.realtime = period_s, ramp_s, realtime
        self.histogram = LatenessHistogram(period_s)
        self.thread = ThreadSetup(notes="virtual time: no real-time settings")
        self.cycles = 0
        self.ramp_start_cycle = -1
        self.bad_cycles = self.max_consecutive_bad = 0

    def run(self) -> None:
        """Prime, cycle until a stop, ramp down, close the backend."""
        if self.realtime:
            self.thread = realtime_thread(LOOP_PRIORITY, cpu=loop_cpu())
        try:
            primed = self.backend.exchange(0.0)  # priming exchange, as in simple_test.c
            if len(primed.responses) != self.levels.extra:
                raise BackendError(f"the backend gives {len(primed.responses)} response "
                                   f"value(s), the channel table {self.levels.extra} "
                                   f"({', '.join(self.levels.extra_names) or 'none'})")
            self._cycles()
        except Exception as exc:  # the backend failed (or a bug here): no further exchange
            self.request.fail(f"backend fault: {describe_error(exc)}", Cause.BACKEND)
        finally:
            self.pacer.stop()
            try:
                self.backend.close()
            except Exception as exc:
                self.request.fail(f"backend fault on close: {describe_error(exc)}",
                                  Cause.BACKEND)

    def _cycles(self) -> None:
        """Every cycle until the end of the ramp-down. One flat loop over locals: it is the hot
        path (about 2 us a cycle here), so nothing is looked up twice."""
        lim, request, ring, stop = self.limits, self.request, self.ring, self.stop
        stim, wait, exchange = self.stimulus, self.pacer.wait, self.backend.exchange
        step, commit, near_full = stim.step, ring.commit, ring.near_full
        row, period = ring.row, self.period_s
        add_lateness = self.histogram.add if self.realtime else None
        max_force, max_disp, max_drive = lim.max_force_n, lim.max_displacement_m, lim.max_drive_v
        max_step = lim.max_drive_slew_v_per_s * period
        first_extra, n_extra = len(CHANNELS), self.levels.extra
        checks, over = self.levels.checks, self.levels.over
        k = consecutive_bad = 0
        drive = ramp_from = 0.0
        ramp_end = ramp_n = -1  # ramping once ramp_end >= 0
        self.pacer.start()
        while True:
            lateness_ns = wait(k)
            sample = exchange(drive)
            force, displacement, ok = sample.force_n, sample.displacement_m, sample.ok
            row[_TIME], row[_DRIVE] = k * period, drive
            row[_FORCE], row[_DISP] = force, displacement
            row[_FREQ], row[_PHASE] = stim.chirp_freq_hz, stim.chirp_phase_rad
            row[_TARGET], row[_AMPLITUDE] = stim.target_force_n, stim.force_amplitude_n
            row[_DRIVE_AMPLITUDE], row[_LATENESS] = stim.drive_amplitude_v, lateness_ns * 1e-9
            row[_OK] = 1.0 if ok else 0.0
            if n_extra:
                responses = sample.responses
                for j in range(n_extra):
                    row[first_extra + j] = responses[j]
            for col, lowest, j in checks:  # the channels' warning and abort levels
                value = abs(row[col])
                if value > lowest and over(j, value, row[_FREQ]) and ramp_end < 0:
                    request.abort(self.levels.abort_reason(j, value, row[_FREQ]), Cause.LIMIT)
            commit()
            k += 1
            self.cycles = k
            if add_lateness is not None:
                add_lateness(lateness_ns)
            if ok:
                consecutive_bad = 0
            else:
                consecutive_bad += 1
                self.bad_cycles += 1
                if consecutive_bad > self.max_consecutive_bad:
                    self.max_consecutive_bad = consecutive_bad
            if ramp_end >= 0:  # ramping down: cycle k sends ramp_from x (1 - (k - start + 1) / n)
                if k >= ramp_end:
                    return
                drive = ramp_from * (ramp_end - k - 1) / ramp_n
                continue
            if consecutive_bad >= lim.max_bad_cycles:
                request.fail(f"backend: {consecutive_bad} consecutive bad cycles "
                             f"(max_bad_cycles = {lim.max_bad_cycles})"
                             + (f"; last: {sample.why}" if sample.why else ""), Cause.BACKEND)
            elif abs(force) > max_force:
                request.abort(f"force limit: |force_n| = {abs(force):.4g} N > "
                              f"max_force_n = {max_force:.4g} N", Cause.LIMIT)
            elif abs(displacement) > max_disp:
                request.abort(f"displacement limit: |displacement_m| = {abs(displacement):.4g} m"
                              f" > max_displacement_m = {max_disp:.4g} m", Cause.LIMIT)
            elif near_full():
                self._ring_full()
            elif stop is not None and stop.is_set():
                request.abort(*_stop_reason(stop))
            elif request.reason is None and stim.done:
                request.finish()
            if request.reason is None:
                try:
                    new = step(force)
                except Exception as exc:
                    request.fail(f"stimulus failed: {describe_error(exc)}", Cause.STIMULUS)
                else:
                    if abs(new) <= max_drive and abs(new - drive) <= max_step:  # NaN: False
                        drive = new
                        continue
                    self._refuse(new, drive)
            ramp_from, ramp_n = drive, ramp_cycles(drive, self.ramp_s, period,
                                                   lim.max_drive_slew_v_per_s)
            self.ramp_start_cycle, ramp_end = k, k + ramp_n
            if ramp_n == 0:
                return
            drive = ramp_from * (ramp_n - 1) / ramp_n

    def _refuse(self, new: float, drive: float) -> None:
        """The stop request for a next drive `new` (V) that is not finite or breaks the drive or
        the slew limit."""
        lim = self.limits
        if not math.isfinite(new):
            self.request.abort(f"drive limit: the stimulus gave a drive of {new} V", Cause.LIMIT)
        elif abs(new) > lim.max_drive_v:
            self.request.abort(f"drive limit: |drive_v| = {abs(new):.4g} V > "
                               f"max_drive_v = {lim.max_drive_v:.4g} V", Cause.LIMIT)
        else:
            self.request.abort(f"drive slew limit: {abs(new - drive) / self.period_s:.4g} V/s > "
                               f"max_drive_slew_v_per_s = {lim.max_drive_slew_v_per_s:.4g} V/s",
                               Cause.LIMIT)

    def _ring_full(self) -> None:
        """A lossless sink is far behind: stop in real time, wait for it in virtual time."""
        ring = self.ring
        if self.realtime:
            self.request.fail(f"a sink fell behind: {ring.backlog()} rows not taken "
                              f"(the ring holds {ring.high_water} before the ramp's reserve)",
                              Cause.SINK)
            return
        while ring.near_full() and self.request.reason is None:
            if self.stop is not None and self.stop.is_set():
                self.request.abort(*_stop_reason(self.stop))
                return
            ring.call_readers()
            time.sleep(0.0005)


(_TIME, _DRIVE, _FORCE, _DISP, _FREQ, _PHASE, _TARGET, _AMPLITUDE, _DRIVE_AMPLITUDE, _LATENESS,
 _OK) = (COLUMN[name] for name in LOOP_COLUMNS)


def run_once(backend: Backend, stimulus: Stimulus, recorder: Sink | None, *, limits: Limits,
             realtime: bool, ramp_s: float, stop: Stop | None = None,
             sinks: Sequence[Sink] = (),
             table: Sequence[TableChannel] = DEFAULT_TABLE) -> RunResult:
    """One run (see the module docstring); `recorder` and `sinks` are fed from the ring; `table`:
    the channels measured (the backend's `Sample.responses` are its `extra_channels`)."""
    if not (math.isfinite(ramp_s) and ramp_s >= 0):
        raise LoopError(f"ramp_s: expected a finite value >= 0 s, got {ramp_s!r}")
    all_sinks = ([recorder] if recorder is not None else []) + list(sinks)
    try:
        info = backend.open()
    except BaseException:
        backend.close()
        raise
    period_s = info.cycle_s
    reserve = ramp_cycles(limits.max_drive_v, ramp_s, period_s, limits.max_drive_slew_v_per_s) + 2
    columns = run_columns(table)
    ring = RingBuffer(math.ceil(RING_S / period_s) + reserve, len(columns), reserve=reserve)
    pacer = Pacer(period_s) if realtime else VirtualPacer()
    request = _StopRequest()
    loop = _Loop(backend, stimulus, ring, pacer, request, stop, limits=limits, period_s=period_s,
                 ramp_s=ramp_s, realtime=realtime, levels=ChannelLevels(table))
    start = StartRecord(time.time(), realtime, info, limits, ramp_s, columns, tuple(table))
    _begin_sinks(all_sinks, start, backend)
    cpu = loop_cpu() if realtime else None
    threads = [SinkThread(s, ring.reader(s.name, lossless=s.lossless), pacer, request.sink_failed,
                          max_block_rows=_BLOCK_ROWS_REALTIME if realtime else _BLOCK_ROWS_VIRTUAL,
                          window_budget_ns=round(_WINDOW_FRACTION * period_s * 1e9),
                          realtime=realtime, loop_cpu=cpu)
               for s in all_sinks]
    loop_thread = threading.Thread(target=loop.run, name="rig-loop", daemon=True)
    with frozen_gc(), _signals_stop(request, stop):
        for t in threads:
            t.start()
        loop_thread.start()
        loop_thread.join()
        for t in threads:
            t.finish()
        for t in threads:
            t.join()
    result = _result(loop, request, ring, threads)
    return _end_sinks(all_sinks, result)


def _begin_sinks(sinks: list[Sink], start: StartRecord, backend: Backend) -> None:
    """Begin every sink; if one fails, end the ones begun, close the backend, and raise."""
    begun: list[Sink] = []
    try:
        for s in sinks:
            s.begin(start)
            begun.append(s)
    except BaseException as exc:
        backend.close()
        failed = RunResult("aborted", f"{s.name} failed to begin: {describe_error(exc)}",
                           Cause.SINK, 0, 0, 0, 0, 0,
                           LatenessHistogram(start.backend.cycle_s).summary(), ThreadSetup(),
                           time.time())
        _end_sinks(begun, failed)
        raise


def _signals_stop(request: _StopRequest, stop: Stop | None
                  ) -> contextlib.AbstractContextManager[None]:
    """While the run goes, a stop signal (Ctrl-C, SIGTERM, SIGHUP: `rig.loop.signals`) requests
    a stop instead of raising KeyboardInterrupt or ending the process wherever the main thread
    happens to be; elsewhere than in the main thread, nothing changes. A `StopSignals` given as
    `stop` belongs to a caller that catches the signals itself (a campaign): the loop polls it."""
    if isinstance(stop, StopSignals):
        return contextlib.nullcontext()
    return catching(lambda signum: request.abort(*stop_reason(signum)))


def _result(loop: _Loop, request: _StopRequest, ring: RingBuffer,
            threads: list[SinkThread]) -> RunResult:
    """The run's result from the loop's counts; a stimulus that reports control quality is asked,
    a backend that counts its bus (`CountsBus`) gives a copy of its counts, read after close."""
    quality = None
    if isinstance(loop.stimulus, ReportsControlQuality):
        try:
            max_db, rms_db = loop.stimulus.control_quality_db()
            quality = (float(max_db), float(rms_db))
        except Exception as exc:
            request.fail(f"stimulus failed to report control quality: {describe_error(exc)}",
                         Cause.STIMULUS)
    return RunResult(
        status="complete" if request.complete else "aborted", reason=request.reason or "",
        cause=Cause.COMPLETE if request.complete else request.cause,
        cycles=loop.cycles, ramp_start_cycle=loop.ramp_start_cycle, bad_cycles=loop.bad_cycles,
        max_consecutive_bad_cycles=loop.max_consecutive_bad, rows_dropped=ring.dropped,
        lateness=loop.histogram.summary(), thread=loop.thread, end_time_unix_s=time.time(),
        control_quality_db=quality,
        sink_errors={t.sink.name: t.error for t in threads if t.error is not None},
        bus=replace(loop.backend.stats) if isinstance(loop.backend, CountsBus) else None,
        channel_warnings=loop.levels.summary())


def _end_sinks(sinks: list[Sink], result: RunResult) -> RunResult:
    """End every sink; a sink that fails to end is named in `sink_errors` and aborts the run."""
    errors = dict(result.sink_errors)
    for s in sinks:
        try:
            s.end(result)
        except Exception as exc:
            errors.setdefault(s.name, f"on end: {describe_error(exc)}")
    if errors == result.sink_errors:
        return result
    first = next(iter(errors.items()))
    status, reason, cause = ((result.status, result.reason, result.cause)
                             if result.status == "aborted"
                             else ("aborted", f"{first[0]} failed: {first[1]}", Cause.SINK))
    return replace(result, status=status, reason=reason, cause=cause, sink_errors=errors)
