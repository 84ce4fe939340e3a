"""The SII EEPROM image of an emulated slave: identity header and the categories SOEM reads.

Layout (ETG.1000.6, word addresses): 0x00-0x07 ESC configuration with its CRC-8 in word 0x07,
0x08 vendor id, 0x0A product code, 0x0C revision, 0x0E serial (u32 each), 0x14-0x17 the
bootstrap mailboxes (receive offset and size, send offset and size), 0x18/0x19 receive
mailbox (master -> slave) offset and size, 0x1A/0x1B send mailbox offset and size (0: no mailbox,
hence no CoE), 0x1C mailbox protocols (0x0004: CoE), 0x3E size, 0x3F version; categories from
0x40, each {type u16, size in words u16, data}: 10 strings, 30 general (data byte 3: the name's
string, byte 5: the CoE details, SOEM's `ssigen + 0x07`), 40 FMMU usage, 41 sync managers (SM0
mailbox out, SM1 mailbox in, SM2 outputs, SM3 inputs), 50 TxPDO (inputs), 51 RxPDO (outputs),
ended by 0xFFFF. A slave with CoE has SOEM read its PDO mapping from CoE (`ecx_readPDOmap`: the
SII's CoE details offer SDO, SDO information and PDO assignment, not complete access); one without
has SOEM size the images from categories 50/51 (`ecx_siiPDO`). Either way SOEM programs the SMs
from category 41.

The addresses: mailboxes at 0x1000 (out) and 0x1080 (in), 128 bytes each, process data behind
them at 0x1100 (outputs) and 0x1180 (inputs), and the bootstrap mailboxes at 0x1000 and 0x10F4,
244 bytes each (words 0x14-0x17): what the SII of real EL3314, EL3062, EL3048 and EL7041 terminals
reads (jeffective/gatorcat info.md, a dump of a real segment), and SOEM's own defaults
(`EC_DEFAULTMBXSM0/1`). The EL3356's, EL5101's and EL41x2's own ESI files were not at hand
(docs/ethercat.md).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

__all__ = ["COE_DETAILS", "INPUT_SM_START", "MAILBOX_IN_START", "MAILBOX_OUT_START",
           "OUTPUT_SM_START", "Pdo", "PdoEntry", "build_sii", "crc8"]

MAILBOX_OUT_START = 0x1000
"""Physical start of the master -> slave mailbox (SM0)."""
MAILBOX_IN_START = 0x1080
"""Physical start of the slave -> master mailbox (SM1)."""
BOOTSTRAP_BYTES = 244
"""Size of each bootstrap mailbox (receive at MAILBOX_OUT_START, send behind it)."""
COE_DETAILS = 0x07
"""SDO (0x01), SDO information (0x02), PDO assignment (0x04); no PDO configuration (the mapping
is fixed), no complete access (SOEM's ECT_COEDET_* bits)."""
OUTPUT_SM_START = 0x1100
"""Physical start of the output sync manager (SM2) in process RAM."""
INPUT_SM_START = 0x1180
"""Physical start of the input sync manager (SM3)."""

_CAT_STRINGS, _CAT_GENERAL, _CAT_FMMU, _CAT_SM, _CAT_TXPDO, _CAT_RXPDO = 10, 30, 40, 41, 50, 51


@dataclass(frozen=True)
class PdoEntry:
    """One mapped object: CoE index/subindex (0/0 for padding), name, CoE data type, bits."""

    index: int
    subindex: int
    name: str
    data_type: int
    bits: int


@dataclass(frozen=True)
class Pdo:
    """A PDO (index 0x1600.. outputs, 0x1A00.. inputs) and its entries, in image order."""

    index: int
    name: str
    entries: tuple[PdoEntry, ...]

    @property
    def bits(self) -> int:
        """Size of the PDO in bits."""
        return sum(e.bits for e in self.entries)


def crc8(data: bytes) -> int:
    """CRC-8 of the SII configuration area (polynomial x^8 + x^2 + x + 1, initial value 0xFF)."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def _category(kind: int, data: bytes) -> bytes:
    if len(data) % 2:
        data += b"\x00"
    return struct.pack("<HH", kind, len(data) // 2) + data


def build_sii(*, vendor_id: int, product_code: int, revision: int, serial: int, name: str,
              inputs: tuple[Pdo, ...], outputs: tuple[Pdo, ...], mailbox_bytes: int = 0
              ) -> bytes:
    """The EEPROM image (bytes, even length): `name` becomes string 1, `inputs` (the default
    TxPDOs) map to SM3, `outputs` to SM2; with `mailbox_bytes` > 0 two mailboxes of that length
    and CoE."""
    strings = [name]

    def string_index(text: str) -> int:
        if text not in strings:
            strings.append(text)
        return strings.index(text) + 1

    pdo_sections = []  # one category for all TxPDOs, one for all RxPDOs (SOEM reads the first)
    for kind, pdos, sm in ((_CAT_TXPDO, inputs, 3), (_CAT_RXPDO, outputs, 2)):
        if not pdos:
            continue
        data = b""
        for pdo in pdos:
            data += struct.pack("<HBBBBH", pdo.index, len(pdo.entries), sm, 0,
                                string_index(pdo.name), 0)
            for e in pdo.entries:
                data += struct.pack("<HBBBBH", e.index, e.subindex,
                                    string_index(e.name) if e.index else 0, e.data_type, e.bits, 0)
        pdo_sections.append(_category(kind, data))

    text = bytes([len(strings)])
    for s in strings:
        raw = s.encode("ascii")
        text += bytes([len(raw)]) + raw
    header = bytearray(128)
    config = struct.pack("<HHHHH", 0x0005 if inputs or outputs else 0x0000, 0, 0, 0, 0)
    header[0:10] = config
    header[14] = crc8(bytes(header[0:14]))
    struct.pack_into("<IIII", header, 0x10, vendor_id, product_code, revision, serial)
    struct.pack_into("<HH", header, 0x7C, 0x000F, 0x0001)  # size: 2 kbit - 1 units; version 1
    if mailbox_bytes:
        struct.pack_into("<HHHH", header, 0x28, MAILBOX_OUT_START, BOOTSTRAP_BYTES,
                         MAILBOX_OUT_START + BOOTSTRAP_BYTES, BOOTSTRAP_BYTES)
        struct.pack_into("<HHHHH", header, 0x30, MAILBOX_OUT_START, mailbox_bytes,
                         MAILBOX_IN_START, mailbox_bytes, 0x0004)
    body = _category(_CAT_STRINGS, text)
    general = bytearray(32)
    general[3] = 1  # name: string 1
    general[5] = COE_DETAILS if mailbox_bytes else 0
    body += _category(_CAT_GENERAL, bytes(general))
    out_bytes = (sum(p.bits for p in outputs) + 7) // 8
    in_bytes = (sum(p.bits for p in inputs) + 7) // 8
    if inputs or outputs or mailbox_bytes:
        body += _category(_CAT_FMMU, bytes([1, 2]))  # FMMU0 outputs, FMMU1 inputs
        sms = (struct.pack("<HHBBBB", MAILBOX_OUT_START, mailbox_bytes, 0x26, 0, 1, 1)
               + struct.pack("<HHBBBB", MAILBOX_IN_START, mailbox_bytes, 0x22, 0, 1, 2)
               if mailbox_bytes else bytes(16))
        sms += struct.pack("<HHBBBB", OUTPUT_SM_START, out_bytes, 0x64, 0, 1 if out_bytes else 0, 3)
        sms += struct.pack("<HHBBBB", INPUT_SM_START, in_bytes, 0x20, 0, 1 if in_bytes else 0, 4)
        body += _category(_CAT_SM, sms)
    body += b"".join(pdo_sections) + b"\xff\xff"
    return bytes(header) + body
