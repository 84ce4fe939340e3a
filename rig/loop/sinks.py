"""Sinks of a run (the recorder, the live view): what they are told (`StartRecord`, `RunResult`)
and the thread that feeds each one from the ring.

A sink is told `begin(start)` before the first cycle (on the caller's thread), gets the rows in
blocks with `consume(rows)` and `flush()` about twice a second (on its own `SinkThread`), and
`end(result)` after the last row (on the caller's thread, also after its own failure, so that it
can close its file). An exception in `consume` or `flush` ends the run: the thread closes its ring
reader (the loop no longer waits for it), stores the error and asks the loop to stop.

In real time, every block of work waits for a window in which the loop sleeps (`Pacer.window`):
the sink then holds the interpreter only while the loop does not need it. The sink threads also get
SCHED_FIFO (below the loop's priority) and keep off the loop's CPU where permitted: a sink thread
that another process preempts while it holds the GIL would hold up the loop for a time slice.
"""

from __future__ import annotations

import enum
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np

from rig.backends.base import BackendInfo, BusStats
from rig.loop.channels import CHANNELS, Channel
from rig.loop.limits import Limits
from rig.loop.ring import RingReader
from rig.loop.timing import SINK_PRIORITY, LatenessSummary, ThreadSetup, other_cpus, realtime_thread
from sim.schema.channels import DEFAULT_TABLE
from sim.schema.channels import Channel as TableChannel

if TYPE_CHECKING:
    from rig.loop.timing import Pacer, VirtualPacer

__all__ = ["Cause", "RunResult", "Sink", "SinkThread", "StartRecord", "describe_error"]

BLOCK_S = 0.1        # a sink takes the rows about every 100 ms
FLUSH_S = 0.5        # and flushes about every 0.5 s: a killed writer loses well under 1 s


@dataclass(frozen=True)
class StartRecord:
    """What the sinks are told before the first cycle."""

    start_time_unix_s: float
    realtime: bool
    backend: BackendInfo
    limits: Limits
    ramp_s: float
    channels: tuple[Channel, ...] = CHANNELS
    """The columns of the rows, in order: `CHANNELS`, then the table's `ch_<name>` ones."""
    table: tuple[TableChannel, ...] = DEFAULT_TABLE
    """The channel table (`sim.schema.channels`) the run measures."""


class Cause(enum.Enum):
    """Why a run ended (`RunResult.cause`, the stop record's `cause`)."""

    COMPLETE = "complete"        # the stimulus is done
    INTERRUPTED = "interrupted"  # Ctrl-C (SIGINT)
    TERMINATED = "terminated"    # SIGTERM or SIGHUP (rig.loop.signals)
    STOPPED = "stopped"          # the caller's stop event (the campaign stops its workers)
    LIMIT = "limit"              # a force, displacement, drive or slew limit
    BACKEND = "backend"          # the rig failed: a fault, too many bad cycles in a row
    STIMULUS = "stimulus"        # the excitation failed
    SINK = "sink"                # a sink failed or fell behind (a full disk)
    CRASH = "crash"              # the run's process died (a campaign's worker): in no file


@dataclass(frozen=True)
class RunResult:
    """How a run ended: `status` "complete" or "aborted" with the first `reason` (text for the
    operator) and its `cause` (what the program decides from: exit codes, the next run)."""

    status: Literal["complete", "aborted"]
    reason: str
    cause: Cause
    cycles: int                      # rows produced, ramp included
    ramp_start_cycle: int            # first row of the ramp-down (-1: none, the backend failed)
    bad_cycles: int                  # cycles whose inputs were not fresh
    max_consecutive_bad_cycles: int
    rows_dropped: int                # rows the ring refused (a stalled lossless sink in the ramp)
    lateness: LatenessSummary
    thread: ThreadSetup              # what the OS granted the loop thread
    end_time_unix_s: float
    control_quality_db: tuple[float, float] | None = None
    sink_errors: dict[str, str] = field(default_factory=dict)  # sink name -> its failure
    bus: BusStats | None = None      # the bus's counts after close (a backend on a bus), else None
    channel_warnings: str = ""       # channels past their warning level: cycles and peak

    @property
    def end_status(self) -> str:
        """`complete` or `aborted: <reason>`, as in the run file."""
        return "complete" if self.status == "complete" else f"aborted: {self.reason}"


class Sink(Protocol):
    """What the loop feeds; `lossless` sinks hold the loop back, lossy ones miss rows."""

    name: str
    lossless: bool

    def begin(self, start: StartRecord) -> None:
        """Before the first cycle: open files, write the start record."""
        ...

    def consume(self, rows: np.ndarray) -> None:
        """A block of rows (rows x channels of `rig.loop.channels`), oldest first."""
        ...

    def flush(self) -> None:
        """Make what was consumed durable (or visible)."""
        ...

    def end(self, result: RunResult) -> None:
        """After the last row (or after this sink failed): write the stop record, close."""
        ...


def describe_error(exc: BaseException) -> str:
    """`Type: first line of the message`, for a stop reason."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


class SinkThread(threading.Thread):
    """Feeds one sink from its ring reader until `finish()`, then drains the rest and flushes."""

    def __init__(self, sink: Sink, reader: RingReader, pacer: Pacer | VirtualPacer,
                 on_failure: Callable[[str], None], *, max_block_rows: int,
                 window_budget_ns: int, realtime: bool, loop_cpu: int | None) -> None:
        super().__init__(name=f"rig-sink-{sink.name}", daemon=True)
        self.sink = sink
        self.reader = reader
        self.error: str | None = None
        self._pacer = pacer
        self._on_failure = on_failure
        self._max_block_rows = max_block_rows
        self._budget_ns = window_budget_ns
        self._realtime = realtime
        self._loop_cpu = loop_cpu
        self._final = False
        self._next_flush = 0.0

    def finish(self) -> None:
        """The loop has ended: drain what is left, flush, and return."""
        self._final = True
        self.reader.wanted.set()

    def run(self) -> None:
        """Take blocks every BLOCK_S (sooner when called), flush every FLUSH_S, in the loop's
        idle windows."""
        if self._realtime:  # not preempted by other processes while it holds the GIL
            realtime_thread(SINK_PRIORITY)
        other_cpus(self._loop_cpu)
        self._next_flush = time.monotonic() + FLUSH_S
        try:
            while True:
                self.reader.wanted.wait(BLOCK_S)  # set early by finish() or a waiting writer
                self.reader.wanted.clear()
                final = self._final
                while self.reader.available():
                    self._pacer.window(self._budget_ns)
                    self.sink.consume(self.reader.read(self._max_block_rows))
                    self._flush(due_only=True)
                self._flush(due_only=not final)
                if final:
                    return
        except Exception as exc:  # any failure of a sink ends the run, with its reason
            self.error = describe_error(exc)
            self.reader.close()
            self._on_failure(f"{self.sink.name} failed: {self.error}")

    def _flush(self, *, due_only: bool) -> None:
        """Flush the sink (in a window) if a flush is due, or now if not `due_only`."""
        if due_only and time.monotonic() < self._next_flush:
            return
        self._pacer.window(self._budget_ns)
        self.sink.flush()
        self._next_flush = time.monotonic() + FLUSH_S
