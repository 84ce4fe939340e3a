"""EtherCAT frames and datagrams (ETG.1000.4): constants, building and walking them in place.

Frame: Ethernet header (destination, source, ethertype 0x88A4), EtherCAT header (u16: length in
bits 0-10, type 1 in bits 12-15), then datagrams: command u8, index u8, address u32 (ADP u16 + ADO
u16, or a logical address), length word u16 (length bits 0-10, circulated bit 14, "more datagrams"
bit 15), IRQ u16, data, working counter u16.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator, Sequence

__all__ = [
    "APRD",
    "APRW",
    "APWR",
    "ARMW",
    "BRD",
    "BRW",
    "BWR",
    "DATAGRAM_HEADER",
    "ETHERTYPE",
    "ETH_HEADER",
    "FPRD",
    "FPRW",
    "FPWR",
    "FRMW",
    "LOGICAL",
    "LRD",
    "LRW",
    "LWR",
    "NOP",
    "FrameError",
    "build_frame",
    "datagrams",
    "read_datagrams",
]

ETHERTYPE = 0x88A4
ETH_HEADER = 14
ECAT_HEADER = 2
DATAGRAM_HEADER = 10
MORE = 0x8000
LENGTH_MASK = 0x07FF

NOP, APRD, APWR, APRW, FPRD, FPWR, FPRW, BRD, BWR, BRW, LRD, LWR, LRW, ARMW, FRMW = range(15)
LOGICAL = frozenset({LRD, LWR, LRW})
"""Commands addressed through FMMUs (process data)."""

_DG = struct.Struct("<BBIHH")


class FrameError(ValueError):
    """A frame that is not a well-formed EtherCAT frame; the message says what is wrong."""


def datagrams(frame: bytearray | memoryview, length: int) -> Iterator[tuple[int, int, int]]:
    """Walk the datagrams of the frame's first `length` bytes: yield (header offset, command,
    data length) of each; the data follows the header, the working counter follows the data."""
    if length < ETH_HEADER + ECAT_HEADER + DATAGRAM_HEADER + 2:
        raise FrameError(f"frame length: expected >= {ETH_HEADER + ECAT_HEADER + 12} bytes, "
                         f"got {length}")
    if frame[12] != 0x88 or frame[13] != 0xA4:
        raise FrameError(f"ethertype: expected 0x88A4, got 0x{frame[12]:02X}{frame[13]:02X}")
    pos = ETH_HEADER + ECAT_HEADER
    while True:
        if pos + DATAGRAM_HEADER + 2 > length:
            raise FrameError(f"datagram at byte {pos}: expected a header within {length} bytes")
        word = frame[pos + 6] | frame[pos + 7] << 8
        n = word & LENGTH_MASK
        if pos + DATAGRAM_HEADER + n + 2 > length:
            raise FrameError(f"datagram at byte {pos}: data length {n} runs past the frame "
                             f"({length} bytes)")
        yield pos, frame[pos], n
        if not word & MORE:
            return
        pos += DATAGRAM_HEADER + n + 2


def build_frame(items: Sequence[tuple[int, int, int, bytes]],
                source: bytes = b"\x01\x01\x01\x01\x01\x01") -> bytearray:
    """A frame of datagrams (command, index, address u32, data), working counters 0, padded to
    the Ethernet minimum of 60 bytes (for tests and benchmarks: SOEM builds the master's)."""
    body = bytearray()
    for i, (cmd, idx, address, data) in enumerate(items):
        word = len(data) | (MORE if i < len(items) - 1 else 0)
        body += _DG.pack(cmd, idx, address, word, 0) + data + b"\x00\x00"
    frame = bytearray(b"\xff" * 6 + source + b"\x88\xa4")
    frame += struct.pack("<H", len(body) | 0x1000) + body
    frame += bytes(max(0, 60 - len(frame)))
    return frame


def read_datagrams(frame: bytearray | bytes, length: int | None = None
                   ) -> list[tuple[int, int, bytes, int]]:
    """(command, address u32, data, working counter) of every datagram of a frame."""
    out = []
    n_total = len(frame) if length is None else length
    for pos, cmd, n in datagrams(bytearray(frame), n_total):
        address = struct.unpack_from("<I", frame, pos + 2)[0]
        data = bytes(frame[pos + DATAGRAM_HEADER:pos + DATAGRAM_HEADER + n])
        wkc = struct.unpack_from("<H", frame, pos + DATAGRAM_HEADER + n)[0]
        out.append((cmd, address, data, wkc))
    return out
