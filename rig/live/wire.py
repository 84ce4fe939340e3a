"""What the acquisition's live sink (`rig.live.view`) and its child process (`rig.live.stream`)
share: where runs stream to (`LiveTarget`), what is said of a run (`RunLabel`), the framing of the
socket between them (`write_frame`, `read_frame`; frames `o` open, `r` rows, `c` close), the open
message, the flush wait at a run's end, and the check that the hub listens.
"""

from __future__ import annotations

import json
import math
import socket
import struct
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any
from urllib.parse import urlparse

from rig.loop.channels import extra_channels
from sim.schema.channels import Channel, column, per_newton

__all__ = ["FLUSH_TIMEOUT_S", "LiveResponse", "LiveTarget", "RunLabel", "campaign_facts",
           "live_responses", "open_message", "reachable", "read_frame", "write_frame"]

FLUSH_TIMEOUT_S = 5.0  # the wait for the last data at the end of a run, s
_HEADER = struct.Struct("<cQ")  # frame kind, payload length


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
    (1-based index, force amplitude N), the sweep's length (s) for the progress, the run's
    HDF5 file (its Welch FRF is computed from it at the run's end; "": none), and from the
    campaign's configuration (`campaign_facts`): the chirp's band (Hz, the FRF plots' frequency
    axis), the reference scenario ("": none) and the repetitions per level (0: unknown)."""

    run_id: str
    level_index: int = 1
    level_n: float = math.nan
    sweep_s: float = math.nan
    run_file: str = ""
    band_hz: tuple[float, float] = (0.0, 10.0)
    reference: str = ""
    repetitions: int = 0

    @property
    def scenario(self) -> str:
        """The scenario: the run id's first part (`safe` of `safe/L1-1N/rep01`)."""
        return self.run_id.strip("/").split("/")[0]

    @property
    def repetition(self) -> int:
        """The repetition of a campaign run id (`rep03`: 3); 0 for another id."""
        last = self.run_id.rsplit("/", 1)[-1]
        return int(last[3:]) if last.startswith("rep") and last[3:].isdigit() else 0


@dataclass(frozen=True)
class LiveResponse:
    """A response channel of the channel table with a column of its own (after the loop's columns
    in every row): name, quantity, SI unit and run-file column (`sim.schema.channels`)."""

    name: str
    quantity: str
    unit: str
    column: str

    @property
    def frf_unit(self) -> str:
        """The unit of its FRF against the force: `m/N`, `(m/s^2)/N`."""
        return per_newton(self.unit)


def live_responses(table: Sequence[Channel]) -> tuple[LiveResponse, ...]:
    """The response channels of a channel table with columns of their own, in column order."""
    return tuple(LiveResponse(c.name, c.quantity, c.si_unit, column(c))
                 for c in extra_channels(table))


def campaign_facts(config: object) -> dict[str, Any]:
    """The `RunLabel` fields from a campaign configuration (the parsed YAML of `campaign.yaml` or
    of a run file's `config_yaml`): `band_hz`, `reference`, `repetitions`; those it lacks are
    left out (the label's defaults)."""
    if not isinstance(config, dict):
        return {}
    facts: dict[str, Any] = {}
    chirp = config.get("chirp")
    if isinstance(chirp, dict):
        band = (chirp.get("f_start_hz"), chirp.get("f_stop_hz"))
        if all(isinstance(f, int | float) for f in band) and band[1] > band[0]:
            facts["band_hz"] = (float(band[0]), float(band[1]))
    if isinstance(config.get("reference"), str):
        facts["reference"] = config["reference"]
    if isinstance(config.get("repetitions"), int):
        facts["repetitions"] = config["repetitions"]
    return facts


def reachable(url: str, timeout_s: float = 0.2) -> bool:
    """True if the hub's TCP port accepts a connection."""
    parsed = urlparse(url)
    try:
        with socket.create_connection((parsed.hostname or "127.0.0.1", parsed.port or 9876),
                                      timeout=timeout_s):
            return True
    except OSError:
        return False


def write_frame(sock: socket.socket, kind: bytes, payload: bytes | memoryview) -> None:
    """One frame: kind (1 byte), length (8 bytes), payload; one system call (no copy of the
    payload) unless the socket takes only part of it."""
    view = memoryview(payload).cast("B")
    parts = [memoryview(_HEADER.pack(kind, len(view))), view]
    while parts:
        sent = sock.sendmsg(parts)
        while parts and sent >= len(parts[0]):
            sent -= len(parts[0])
            parts.pop(0)
        if parts:
            parts[0] = parts[0][sent:]


def read_frame(sock: socket.socket) -> tuple[bytes, bytearray] | None:
    """The next frame, or None once the peer has closed."""
    head = _read_exactly(sock, _HEADER.size)
    if head is None:
        return None
    kind, size = _HEADER.unpack(bytes(head))
    payload = _read_exactly(sock, size)
    return None if payload is None else (kind, payload)


def _read_exactly(sock: socket.socket, size: int) -> bytearray | None:
    buffer = bytearray(size)
    view, got = memoryview(buffer), 0
    while got < size:
        n = sock.recv_into(view[got:])
        if n == 0:
            return None
        got += n
    return buffer


def open_message(target: LiveTarget, label: RunLabel, cycle_s: float, text: str,
                 responses: tuple[LiveResponse, ...] = ()) -> bytes:
    """The payload of the `o` frame; the rows that follow have the loop's columns, then one per
    response in `responses`."""
    return json.dumps({"target": asdict(target), "label": asdict(label), "cycle_s": cycle_s,
                       "text": text, "responses": [asdict(r) for r in responses]}).encode()
