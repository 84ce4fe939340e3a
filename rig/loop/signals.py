"""Stop signals: SIGINT (Ctrl-C), SIGTERM and SIGHUP stop a run, or a campaign, in order.

A handler only records the first signal (`StopSignals.set`: one attribute written); the loop polls
it every cycle (`is_set`) beside its other stop requests, so the run ramps its drive down and its
file says why: `aborted: interrupted (Ctrl-C)` (cause `interrupted`) or `aborted: terminated
(SIGTERM)` / `(SIGHUP)` (cause `terminated`). The process then exits with 128 + the signal's
number (130, 143, 129), as a shell reports a process the signal ended.

`catching(on_signal)` installs the handlers for a `with` block in the main thread (elsewhere
signals cannot be caught and nothing changes); `install(on_signal)` for good (a worker process).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator

from rig.loop.sinks import Cause

__all__ = ["SIGNAL_OF_CAUSE", "STOP_SIGNALS", "StopSignals", "catching", "install", "stop_reason"]

STOP_SIGNALS: dict[int, tuple[str, Cause]] = {
    signal.SIGINT: ("interrupted (Ctrl-C)", Cause.INTERRUPTED),
    signal.SIGTERM: ("terminated (SIGTERM)", Cause.TERMINATED),
    signal.SIGHUP: ("terminated (SIGHUP)", Cause.TERMINATED),
}
"""Each stop signal's reason (the run file's text) and cause."""

SIGNAL_OF_CAUSE = {Cause.INTERRUPTED: signal.SIGINT, Cause.TERMINATED: signal.SIGTERM}
"""The signal a run's stop cause stands for, where only the cause is known."""


def stop_reason(signum: int) -> tuple[str, Cause]:
    """The reason and cause of a run stopped by signal `signum`."""
    return STOP_SIGNALS[signum]


class StopSignals:
    """The first stop signal received (`signum`, 0 before any). Set from a signal handler or
    another thread; read by the loop every cycle, so `is_set` is one attribute compare."""

    def __init__(self) -> None:
        self.signum = 0

    def set(self, signum: int) -> None:
        """Record `signum` unless a signal came before."""
        if not self.signum:
            self.signum = signum

    def is_set(self) -> bool:
        """Whether a stop signal has come."""
        return self.signum != 0

    @property
    def reason(self) -> tuple[str, Cause]:
        """The reason and cause of the runs it stops (see `stop_reason`)."""
        return stop_reason(self.signum)

    @property
    def exit_code(self) -> int:
        """128 + the signal's number: 130 (SIGINT), 143 (SIGTERM), 129 (SIGHUP)."""
        return 128 + self.signum


OnSignal = Callable[[int], None]


def install(on_signal: OnSignal) -> dict[int, object]:
    """Have every stop signal call `on_signal(signum)` (main thread only); returns the previous
    handlers."""
    return {s: signal.signal(s, lambda signum, _frame: on_signal(signum)) for s in STOP_SIGNALS}


@contextlib.contextmanager
def catching(on_signal: OnSignal) -> Iterator[None]:
    """Within the block, the stop signals call `on_signal(signum)` instead of ending the process
    (or raising KeyboardInterrupt); the previous handlers are back after it. Outside the main
    thread nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = install(on_signal)
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)  # type: ignore[arg-type]
