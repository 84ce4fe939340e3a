"""The live view: a lossy sink that streams a run into rerun (entity paths: `rig.live.blueprint`,
docs/live-view.md).

    hub = LiveHub(HubOptions(view=True, rrd=Path("campaign.rrd")))   # rig.live.hub
    target = hub.start("demo-campaign")
    view = LiveView(target, RunLabel("safe/L1-1N/rep01"))
    run_once(backend, stimulus, recorder, ..., sinks=[view])
    run_campaign(..., sinks=LiveViewFactory(target, sweep_s=202.0))

`LiveView` is fed from the ring buffer by a lossy reader on its own `rig.loop.sinks.SinkThread`: the
loop never waits for it. All the rerun work is in a child process per run (`rig.live.stream`): the
sink thread only copies its block out of the ring and writes it to a socket in one frame, one
system call that does not hold the interpreter, so the loop's cost is the ring's and the sink's
share of the GIL is a copy (benchmarks/live.py). The child takes the frames off the socket as they
come and drops its oldest blocks if it falls behind; if the sink thread itself falls behind, the
ring overtakes it. Either way the run's event log says so, and the run file has every row: the
child computes the run's Welch FRF from it (`RunLabel.run_file`) at the end.

Each run's child opens its own rerun stream with the campaign's recording id (so that worker
processes stream their runs too): a viewer or file shows one recording, a subtree per run. It sends
to one gRPC endpoint, the hub (`rig.live.hub`: a viewer, a `rerun --serve-grpc` server, a
`rerun --save` writer), never to an in-process buffer: rerun's client buffers without limit while
nobody listens, so the child checks the hub about once a second and goes quiet once it is gone.
Memory is bounded by about a second of rows here and by the hub's own limits there.
"""

from __future__ import annotations

import json
import logging
import math
import os
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rig.live.blueprint import run_path
from rig.live.wire import (
    FLUSH_TIMEOUT_S,
    LiveTarget,
    RunLabel,
    campaign_facts,
    live_responses,
    open_message,
    write_frame,
)
from rig.loop.channels import COLUMN
from sim.schema.configfile import ConfigError, parse_data

if TYPE_CHECKING:
    from rig.loop.cycle import RunResult, StartRecord
    from rig.manifest import PlannedRun

__all__ = ["LiveView", "LiveViewFactory"]

_log = logging.getLogger("rig.live")
_T = COLUMN["time_s"]
SEND_TIMEOUT_S = 10.0  # a child that takes no rows for this long is given up, s
READY_TIMEOUT_S = 30.0  # the child's start-up (imports, connection to the hub), s
SOCKET_BUFFER_BYTES = 4 << 20  # asked for (the kernel may grant less): a block fits at once


@dataclass(frozen=True)
class LiveViewFactory:
    """`rig.campaign.SinkFactory`: one `LiveView` per planned run (and its run file, for the
    Welch FRF; the campaign's `campaign.yaml` beside its `runs/` folder gives the band, the
    reference and the repetitions, `rig.live.wire.campaign_facts`). Pickles (worker processes)."""

    target: LiveTarget
    sweep_s: float = math.nan

    def __call__(self, run: PlannedRun, run_file: Path) -> list[LiveView]:
        return [LiveView(self.target, RunLabel(run.run_id, run.level_index, run.level_n,
                                               self.sweep_s, str(run_file),
                                               **_campaign_facts(run_file, run.run_id)))]


def _campaign_facts(run_file: Path, run_id: str) -> dict:
    """`campaign_facts` of the campaign.yaml of the folder holding `runs/<run_id>.h5` (none if
    the file is elsewhere or the YAML is unreadable: the label's defaults)."""
    parts = Path(run_file).parts
    tail = ("runs", *run_id.split("/"))
    if len(parts) <= len(tail) or parts[-len(tail):-1] != tail[:-1]:
        return {}
    try:
        text = Path(*parts[:-len(tail)], "campaign.yaml").read_text()
        return campaign_facts(parse_data(text, "campaign.yaml"))
    except (OSError, ConfigError):
        return {}


class LiveView:
    """The live view of one run: a `rig.loop.sinks.Sink` with `lossless = False` (module docstring).

    `begin` starts the child process that streams (`rig.live.stream`) and waits until it has
    opened its stream (about a second: imports, connection); `consume` hands it the rows
    over a socket (the sink thread blocks there, without the interpreter, if the child is slow:
    the ring then overtakes the view, never the loop); `end` sends the run's end and waits for the
    child to flush. `rows` counts the rows handed over, `missed` those the ring overtook,
    `streamed` (after `end`) those the child streamed (it drops the oldest blocks when it falls
    behind), `muted` turns True if the child is gone (the run goes on without its live view).
    """

    name = "live"
    lossless = False

    def __init__(self, target: LiveTarget, label: RunLabel) -> None:
        self.target = target
        self.label = label
        self.path = run_path(label.run_id)
        self.rows = 0
        self.missed = 0
        self.streamed = 0
        self.muted = False
        self._sock: socket.socket | None = None
        self._child: subprocess.Popen[bytes] | None = None
        self._cycle_s = math.nan
        self._next_row = 0

    def begin(self, start: StartRecord) -> None:
        """Start the child and send it the run's start."""

        mode = "real time" if start.realtime else "virtual time"
        self._cycle_s = start.backend.cycle_s
        ours, theirs = socket.socketpair()
        ours.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCKET_BUFFER_BYTES)
        theirs.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, SOCKET_BUFFER_BYTES)
        env = dict(os.environ, RERUN_ANALYTICS="false")
        self._child = subprocess.Popen([sys.executable, "-m", "rig.live.stream",
                                        str(theirs.fileno())], pass_fds=(theirs.fileno(),),
                                       stdin=subprocess.DEVNULL, env=env)
        theirs.close()
        ours.settimeout(SEND_TIMEOUT_S)
        self._sock = ours
        if self._send(b"o", open_message(self.target, self.label, self._cycle_s,
                                         f"{start.backend.kind} backend "
                                         f"({start.backend.description}), {mode}",
                                         live_responses(start.table))):
            self._wait_ready()

    def _wait_ready(self) -> None:
        """Wait (before the first cycle) until the child has opened its stream, so that its
        start-up (imports, connection) does not compete with the loop; mute if it does not."""
        assert self._sock is not None
        self._sock.settimeout(READY_TIMEOUT_S)
        try:
            ready = self._sock.recv(1) == b"k"
        except OSError:
            ready = False
        self._sock.settimeout(SEND_TIMEOUT_S)
        if not ready:
            self.muted = True
            _log.warning("live view: the child of %s did not start within %s s; not streamed",
                         self.label.run_id, READY_TIMEOUT_S)

    def consume(self, rows: np.ndarray) -> None:
        """Hand a block to the child in one frame, from the ring's copy (never raises: a failing
        live view does not stop a run)."""
        if self.muted or len(rows) == 0:
            return
        first = round(rows[0, _T] / self._cycle_s)
        self.missed += max(first - self._next_row, 0)
        self._next_row = first + len(rows)
        if self._send(b"r", np.ascontiguousarray(rows, dtype=np.float64)):
            self.rows += len(rows)

    def flush(self) -> None:
        """Nothing: the child streams as it goes."""

    def end(self, result: RunResult) -> None:
        """Send the end (status, counts, lateness) and wait for the child to flush and exit."""

        lat = result.lateness
        text = (f"{result.cycles} cycles, {result.bad_cycles} bad, lateness p99 "
                f"{lat.p99_s * 1e6:.0f} us"
                + (f", sink errors {result.sink_errors}" if result.sink_errors else ""))
        sent = self._send(b"c", json.dumps({"status": result.end_status, "text": text}).encode())
        sock, child, self._sock, self._child = self._sock, self._child, None, None
        if sock is not None:
            if sent:
                self._read_summary(sock, FLUSH_TIMEOUT_S + SEND_TIMEOUT_S)
            sock.close()
        if child is not None:
            try:
                child.wait(FLUSH_TIMEOUT_S + SEND_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                _log.warning("live view: the child of %s did not exit; killed", self.label.run_id)
                child.kill()
                child.wait()

    def _read_summary(self, sock: socket.socket, timeout_s: float) -> None:
        """The child's counts after its close (JSON {rows, missed}, then EOF): `streamed`."""
        sock.settimeout(timeout_s)
        parts = []
        try:
            while chunk := sock.recv(4096):
                parts.append(chunk)
            self.streamed = int(json.loads(b"".join(parts))["rows"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            _log.warning("live view: no counts from the child of %s (%s)", self.label.run_id, exc)

    def _send(self, kind: bytes, payload: bytes | np.ndarray) -> bool:
        """One frame to the child; False (and muted) if it is gone or stuck."""

        if self.muted or self._sock is None:
            return False
        try:
            write_frame(self._sock, kind, payload)
            return True
        except OSError as exc:
            self.muted = True
            _log.warning("live view: %s is no longer streamed (%s)", self.label.run_id, exc)
            return False
