"""CoE (CANopen over EtherCAT) in an emulated slave: its object dictionary and mailbox server.

The frames, as ETG.1000.6 defines them and SOEM builds and parses them (`ethercatcoe.c`,
`ethercattype.h` of the SOEM inside pysoem's source distribution), all little-endian:
- mailbox header, 6 bytes: length u16 (bytes after the header), address u16, channel/priority
  u8, type | counter << 4 u8 (type 3: CoE);
- CoE header, u16: number (9 bits) | service << 12 (2 SDO request, 3 SDO response, 8 SDO
  information);
- SDO: command u8, index u16, subindex u8 (an abort: command 0x80, the abort code u32 after, sent
  by the slave as the "Abort SDO Transfer Request", CoE service 2), then 4 bytes: the data
  (expedited: command bit 1, the size 4 - bits 2-3) or the complete size u32 followed by the data
  (normal); segments carry command u8 (toggle 0x10, last 0x01, unused bytes << 1) and up to 7 or
  more bytes;
- SDO information: opcode u8 (incomplete 0x80), reserved u8, fragments left u16, then the
  service's data (object list, object description, entry description, or an error u32).
Complete access is not offered (the SII's CoE details say so: SOEM then reads the PDO mapping
entry by entry, `ecx_readPDOmap`); a complete-access request is aborted 0x06010000.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = [
    "ABORT_TEXT",
    "RO",
    "RW",
    "RW_PREOP",
    "CoeObject",
    "CoeServer",
    "DataType",
    "Entry",
    "ObjectDictionary",
    "SdoAbort",
]

MBX_HEADER = struct.Struct("<HHBB")
COE_TYPE = 3
_SDO_REQ, _SDO_RES, _SDO_INFO = 2, 3, 8
_PRE_OP, _SAFE_OP, _OP = 2, 4, 8

# object access (ETG.1000.6 Table 58): read in PRE-OP, SAFE-OP, OP (bits 0-2), write (bits 3-5)
RO = 0x0007
RW = 0x003F
RW_PREOP = 0x000F  # written in PRE-OP only (PDO assignment)
_WRITE_BIT = {_PRE_OP: 0x0008, _SAFE_OP: 0x0010, _OP: 0x0020}

ABORT_TEXT = {
    0x05030000: "toggle bit not changed", 0x05040001: "command specifier not valid or unknown",
    0x06010000: "unsupported access to an object",
    0x06010002: "attempt to write to a read only object",
    0x06020000: "the object does not exist in the object directory",
    0x06070010: "data type does not match, length of service parameter does not match",
    0x06090011: "subindex does not exist",
    0x06090030: "value range of parameter exceeded",
    0x06090031: "value of parameter written too high",
    0x08000022: "data cannot be transferred or stored because of the present device state",
}
"""The abort codes the emulated slaves give (ETG.1000.6 Table 41; SOEM's `ec_sdoerrorlist`)."""


class SdoAbort(Exception):
    """An SDO request refused with `code` (an `ABORT_TEXT` key)."""

    def __init__(self, code: int) -> None:
        self.code = code
        super().__init__(f"SDO abort 0x{code:08X}: {ABORT_TEXT.get(code, 'unknown')}")


@dataclass(frozen=True)
class DataType:
    """A CoE data type (ETG.1020 codes, as SOEM's ECT_BOOLEAN ...) and its `struct` format."""

    code: int
    bits: int
    fmt: str


BOOL, INT8, INT16, INT32 = (DataType(1, 1, "<B"), DataType(2, 8, "<b"), DataType(3, 16, "<h"),
                            DataType(4, 32, "<i"))
UINT8, UINT16, UINT32, REAL32 = (DataType(5, 8, "<B"), DataType(6, 16, "<H"),
                                 DataType(7, 32, "<I"), DataType(8, 32, "<f"))
STRING = DataType(9, 0, "")
UINT64 = DataType(0x1B, 64, "<Q")


@dataclass
class Entry:
    """One subindex: its name, data type, access (`RO`, `RW`, `RW_PREOP`), current value (a
    number, or the text of a string) and the highest value a write may give it (None: the
    type's)."""

    name: str
    dtype: DataType
    value: int | float | str
    access: int = RO
    highest: int | None = None

    @property
    def bits(self) -> int:
        """Bit length (a string's: 8 per character)."""
        return 8 * len(str(self.value)) if self.dtype is STRING else self.dtype.bits

    def encode(self) -> bytes:
        """The value as the SDO transfers it (a BOOL as one byte)."""
        if self.dtype is STRING:
            return str(self.value).encode("ascii")
        return struct.pack(self.dtype.fmt, self.value)

    def decode(self, data: bytes) -> int | float | str:
        """The value of `data` (SdoAbort 0x06070010 if its length is not the type's)."""
        if self.dtype is STRING:
            return data.decode("ascii", errors="replace")
        size = struct.calcsize(self.dtype.fmt)
        if len(data) != size:
            raise SdoAbort(0x06070010)
        value = struct.unpack(self.dtype.fmt, data)[0]
        if self.dtype is BOOL and value > 1:
            raise SdoAbort(0x06090030)
        return value


@dataclass
class CoeObject:
    """An object: index, name, its entries by subindex (a VAR has only subindex 0; an ARRAY or
    RECORD has subindex 0 = the highest subindex, then its entries)."""

    index: int
    name: str
    entries: dict[int, Entry]
    code: int = 9  # object code: 7 VAR, 8 ARRAY, 9 RECORD

    @property
    def max_subindex(self) -> int:
        """The highest subindex."""
        return max(self.entries)


Listener = Callable[[int, int], None]
"""Called with (index, subindex) after a successful download."""


@dataclass
class ObjectDictionary:
    """A slave's objects by index, with SDO-style access rules; `state` gives the AL state."""

    objects: dict[int, CoeObject]
    state: Callable[[], int]
    listeners: list[Listener] = field(default_factory=list)
    check: Callable[[int, int, int | float | str], None] | None = None
    """Called before a write takes effect (index, subindex, new value): raises SdoAbort to
    refuse a value the slave cannot take (an unknown PDO in an assignment)."""

    def entry(self, index: int, subindex: int) -> Entry:
        """The entry, or SdoAbort 0x06020000 / 0x06090011."""
        obj = self.objects.get(index)
        if obj is None:
            raise SdoAbort(0x06020000)
        entry = obj.entries.get(subindex)
        if entry is None:
            raise SdoAbort(0x06090011)
        return entry

    def value(self, index: int, subindex: int) -> int | float | str:
        """The entry's current value."""
        return self.entry(index, subindex).value

    def upload(self, index: int, subindex: int) -> bytes:
        """SDO upload (read): the entry's bytes."""
        return self.entry(index, subindex).encode()

    def download(self, index: int, subindex: int, data: bytes) -> None:
        """SDO download (write) in the present AL state."""
        entry = self.entry(index, subindex)
        if not entry.access & 0x0038:
            raise SdoAbort(0x06010002)
        if not entry.access & _WRITE_BIT.get(self.state(), 0):
            raise SdoAbort(0x08000022)
        value = entry.decode(data)
        if entry.highest is not None and value > entry.highest:  # type: ignore[operator]
            raise SdoAbort(0x06090031)
        if self.check is not None:
            self.check(index, subindex, value)
        entry.value = value
        for listener in self.listeners:
            listener(index, subindex)


_HEAD = 6 + 2  # mailbox header + CoE header
_SDO = struct.Struct("<BHB")
_INFO = struct.Struct("<BBH")


class CoeServer:
    """Answers the CoE mailbox requests of one slave from its `dictionary`; `size` is the
    mailbox's length (SM0 and SM1), bytes. `handle(request) -> reply` (both whole mailboxes)."""

    def __init__(self, dictionary: ObjectDictionary, size: int) -> None:
        self.od = dictionary
        self.size = size
        self._counter = 0
        self._upload: tuple[bytes, int] | None = None    # data left to upload, toggle
        self._download: tuple[int, int, bytearray, int] | None = None  # index, sub, data, size

    def handle(self, request: bytes | bytearray) -> bytes | None:
        """The reply to one mailbox written by the master, or None (not CoE: ignored)."""
        length, _, _, kind = MBX_HEADER.unpack_from(request, 0)
        if kind & 0x0F != COE_TYPE or length < 2:
            return None
        service = struct.unpack_from("<H", request, 6)[0] >> 12
        body = bytes(request[_HEAD:6 + length])
        if service == _SDO_REQ:
            payload = self._sdo(body)
            # an abort is the "Abort SDO Transfer Request" (ETG.1000.6), CoE service 2, even
            # from the slave: SOEM takes an SDO response (3) as a success whatever its command
            return self._reply(_SDO_REQ if payload[0] == 0x80 else _SDO_RES, payload)
        if service == _SDO_INFO:
            return self._reply(_SDO_INFO, self._info(body))
        return None

    def _reply(self, service: int, payload: bytes) -> bytes:
        self._counter = self._counter % 7 + 1
        frame = MBX_HEADER.pack(2 + len(payload), 0, 0, COE_TYPE | self._counter << 4)
        frame += struct.pack("<H", service << 12) + payload
        return frame + bytes(self.size - len(frame))

    # -- SDO ----------------------------------------------------------------------------------
    def _sdo(self, body: bytes) -> bytes:
        command = body[0]
        index, sub = (struct.unpack_from("<HB", body, 1) if len(body) >= 4 else (0, 0))
        try:
            return self._sdo_command(command, index, sub, body)
        except SdoAbort as abort:
            self._upload = self._download = None
            return _SDO.pack(0x80, index, sub) + struct.pack("<I", abort.code)

    def _sdo_command(self, command: int, index: int, sub: int, body: bytes) -> bytes:
        ccs = command >> 5
        if command & 0x10 and ccs in (1, 2):  # complete access (initiate download / upload)
            raise SdoAbort(0x06010000)
        if ccs == 2:  # initiate upload
            data = self.od.upload(index, sub)
            if len(data) <= 4:
                return (_SDO.pack(0x43 | (4 - len(data)) << 2, index, sub)
                        + data + bytes(4 - len(data)))
            room = self.size - _HEAD - 8
            self._upload = (data[room:], 0) if len(data) > room else None
            return _SDO.pack(0x41, index, sub) + struct.pack("<I", len(data)) + data[:room]
        if ccs == 3:  # upload segment
            return self._upload_segment(command)
        if ccs == 1:  # initiate download
            if command & 0x02:  # expedited
                size = 4 - (command >> 2 & 0x03) if command & 0x01 else 4
                self.od.download(index, sub, body[4:4 + size])
                return _SDO.pack(0x60, index, sub) + bytes(4)
            total = struct.unpack_from("<I", body, 4)[0]
            data = body[8:]
            if len(data) >= total:
                self.od.download(index, sub, data[:total])
            else:
                self._download = (index, sub, bytearray(data), total)
            return _SDO.pack(0x60, index, sub) + bytes(4)
        if ccs == 0:  # download segment
            return self._download_segment(command, body)
        raise SdoAbort(0x05040001)

    def _upload_segment(self, command: int) -> bytes:
        if self._upload is None:
            raise SdoAbort(0x05040001)
        data, toggle = self._upload
        if command & 0x10 != toggle:
            raise SdoAbort(0x05030000)
        room = self.size - _HEAD - 1
        chunk, rest = data[:room], data[room:]
        self._upload = (rest, toggle ^ 0x10) if rest else None
        unused = max(0, 7 - len(chunk))
        return bytes([toggle | unused << 1 | (0 if rest else 0x01)]) + chunk + bytes(unused)

    def _download_segment(self, command: int, body: bytes) -> bytes:
        if self._download is None:
            raise SdoAbort(0x05040001)
        index, sub, data, total = self._download
        data += body[1:len(body) - (command >> 1 & 0x07)] if command & 0x01 else body[1:]
        if command & 0x01:
            self._download = None
            self.od.download(index, sub, bytes(data[:total]))
        return bytes([0x20 | command & 0x10]) + bytes(7)

    # -- SDO information ----------------------------------------------------------------------
    def _info(self, body: bytes) -> bytes:
        opcode = body[0] & 0x7F
        data = body[4:]
        try:
            if opcode == 0x01:  # object list (list type 1: all objects)
                indices = sorted(self.od.objects)
                room = (self.size - _HEAD - 4 - 2) // 2
                return _INFO.pack(0x02, 0, 0) + struct.pack(f"<H{len(indices[:room])}H", 1,
                                                           *indices[:room])
            if opcode == 0x03:  # object description
                obj = self.od.objects.get(struct.unpack_from("<H", data)[0])
                if obj is None:
                    raise SdoAbort(0x06020000)
                dtype = obj.entries[0].dtype.code if obj.code == 7 else UINT8.code
                return _INFO.pack(0x04, 0, 0) + struct.pack(
                    "<HHBB", obj.index, dtype, obj.max_subindex, obj.code) + obj.name.encode()
            if opcode == 0x05:  # entry description
                index, sub = struct.unpack_from("<HB", data)
                entry = self.od.entry(index, sub)
                return _INFO.pack(0x06, 0, 0) + struct.pack(
                    "<HBBHHH", index, sub, 0, entry.dtype.code, entry.bits,
                    entry.access) + entry.name.encode()
        except SdoAbort as abort:
            return _INFO.pack(0x07, 0, 0) + struct.pack("<I", abort.code)
        return _INFO.pack(0x07, 0, 0) + struct.pack("<I", 0x05040001)
