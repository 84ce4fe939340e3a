"""A line of emulated slaves: every datagram of a frame passes every reachable slave in bus order.

Addressing (ETG.1000.4): auto-increment (AP*) - each slave increments ADP, the one that sees 0
answers; configured address (FP*) - the slave whose station address equals ADP; broadcast (B*) -
every slave (BRD ORs its data into the frame), ADP incremented by each; logical (L*) - every slave
through its FMMUs. ARMW/FRMW (distributed clocks) and NOP pass unanswered. A cable pull after
slave k leaves slaves k+1.. unreachable: slave k closes its port 1 and returns the frame.
"""

from __future__ import annotations

import struct

from sim.ethercat.esc import SlaveController
from sim.ethercat.frames import (
    APRD,
    APRW,
    APWR,
    BRD,
    BRW,
    BWR,
    DATAGRAM_HEADER,
    FPRD,
    FPRW,
    FPWR,
    LOGICAL,
    datagrams,
)

__all__ = ["Segment", "SegmentError"]

_AUTO = frozenset({APRD, APWR, APRW})
_FIXED = frozenset({FPRD, FPWR, FPRW})
_BROADCAST = frozenset({BRD, BWR, BRW})
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")


class SegmentError(ValueError):
    """A segment operation with an out-of-range parameter."""


class Segment:
    """The slaves of one EtherCAT segment, position 0 next to the master."""

    def __init__(self, slaves: list[SlaveController]) -> None:
        if not slaves:
            raise SegmentError("slaves: expected at least one slave, got none")
        self.slaves = slaves
        self.reachable = len(slaves)
        self._links()

    def _links(self) -> None:
        for i, s in enumerate(self.slaves):
            s.set_link(i + 1 < self.reachable)

    def pull_cable(self, first_lost: int) -> None:
        """Cut the line before slave `first_lost` (0-based): it and all after it are unreachable."""
        if not 0 <= first_lost < len(self.slaves):
            raise SegmentError(f"first_lost: expected a position in 0..{len(self.slaves) - 1}, "
                               f"got {first_lost}")
        self.reachable = min(self.reachable, first_lost)
        self._links()

    def process(self, frame: bytearray, length: int, now: float) -> bool:
        """Pass the frame's datagrams through the reachable slaves, in place, at time `now`
        (monotonic s); True if it carried process data (a logical datagram)."""
        reach = self.slaves[:self.reachable]
        for s in reach:
            s.now = now
        process_data = False
        for pos, cmd, n in datagrams(frame, length):
            data = pos + DATAGRAM_HEADER
            wkc = 0
            if cmd in LOGICAL:
                process_data = True
                laddr = _U32.unpack_from(frame, pos + 2)[0]
                for s in reach:
                    wkc += s.logical(cmd, laddr, frame, data, n)
            elif cmd in _FIXED:
                adp, ado = struct.unpack_from("<HH", frame, pos + 2)
                for s in reach:
                    if s.station == adp:
                        wkc += s.physical(cmd, ado, frame, data, n)
                        break
            elif cmd in _AUTO or cmd in _BROADCAST:
                adp, ado = struct.unpack_from("<HH", frame, pos + 2)
                auto = cmd in _AUTO
                for s in reach:
                    if not auto or adp == 0:
                        wkc += s.physical(cmd, ado, frame, data, n)
                    adp = (adp + 1) & 0xFFFF
                _U16.pack_into(frame, pos + 2, adp)
            if wkc:
                at = data + n
                _U16.pack_into(frame, at, (_U16.unpack_from(frame, at)[0] + wkc) & 0xFFFF)
        return process_data

    def next_deadline(self) -> float | None:
        """The earliest running watchdog deadline of any slave (monotonic s), or None."""
        deadlines = [d for s in self.slaves if (d := s.watchdog_deadline()) is not None]
        return min(deadlines) if deadlines else None

    def check_watchdogs(self, now: float) -> list[SlaveController]:
        """Apply every slave's watchdog at `now`; the slaves whose watchdog ran out now."""
        return [s for s in self.slaves if s.check_watchdog(now)]
