"""CoE (SDO) work of the EtherCAT master at bring-up, never in the cycle: the bus file's start-up
writes with their read-back, the objects recorded into the run's start record, the PDO mapping as
SOEM reads it, and the DAC's safe state as the terminal holds it.

Every message names the interface, the slave (position and name), the object and, for a refused
access, the SDO abort code and its text. A mailbox frame lost to a stalled host is read again
(`ATTEMPTS`); an SDO abort is the slave's answer and is not.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable, Iterable

from rig.backends.base import BackendError
from sim.schema.bus import (
    CoeWrite,
    SignalSpec,
    SlaveSpec,
    dac_safe_state_objects,
    parse_object,
)

__all__ = ["ATTEMPTS", "EL41X2", "Entries", "dac_safe_state", "image_mismatch", "read_entries",
           "record", "startup_hook"]

ATTEMPTS = 3
EL41X2 = re.compile(r"^EL41\d2(-\d{4})?$")
"""The DACs whose safe state the master reads (Beckhoff's EL41x2 family: EL4102, EL4132 ...)."""


def _errors() -> tuple[type[Exception], ...]:
    import pysoem

    return pysoem.SdoError, pysoem.MailboxError, pysoem.WkcError, pysoem.PacketError


def _why(exc: Exception) -> str:
    code = getattr(exc, "abort_code", None)
    return (f"SDO abort 0x{code:08X} ({getattr(exc, 'desc', '')})" if code is not None
            else f"{type(exc).__name__}: {exc}")


def _read(slave: object, index: int, sub: int, size: int | None = None) -> bytes:
    """One SDO upload, read again after a lost mailbox frame (`ATTEMPTS`); an abort raises."""
    import pysoem

    for attempt in range(ATTEMPTS):
        try:
            args = (index, sub) if size is None else (index, sub, size)
            return bytes(slave.sdo_read(*args))  # type: ignore[attr-defined]
        except _errors() as exc:
            if isinstance(exc, pysoem.SdoError) or attempt == ATTEMPTS - 1:
                raise
    raise AssertionError("unreachable")


def _slave_text(interface: str, position: int, name: str) -> str:
    return f"EtherCAT on {interface}: slave {position + 1} ({name})"


Entries = list[tuple[int, int, int]]
"""A PDO mapping as (index, subindex, bits) in image order (`read_entries`)."""


def read_entries(slave: object, output: bool) -> Entries:
    """The (index, subindex, bits) of every entry the slave's assigned output (0x1C12) or input
    (0x1C13) PDOs map, in image order, read over CoE: `ATTEMPTS` tries, then the last error."""
    assign = 0x1C12 if output else 0x1C13
    for attempt in range(ATTEMPTS):
        try:
            entries = []
            for i in range(1, slave.sdo_read(assign, 0)[0] + 1):  # type: ignore[attr-defined]
                pdo = struct.unpack("<H", slave.sdo_read(assign, i)[:2])[0]  # type: ignore
                for j in range(1, slave.sdo_read(pdo, 0)[0] + 1):  # type: ignore[attr-defined]
                    word = struct.unpack("<I", slave.sdo_read(pdo, j)[:4])[0]  # type: ignore
                    entries.append((word >> 16, word >> 8 & 0xFF, word & 0xFF))
            return entries
        except _errors() as exc:
            if attempt == ATTEMPTS - 1:
                raise BackendError(f"cannot read the PDO mapping (0x{assign:04X}) of "
                                   f"{slave.name} over CoE: {type(exc).__name__} "  # type: ignore
                                   f"{exc}") from None
    raise AssertionError("unreachable")


def image_mismatch(slaves: list, positions: Iterable[int],
                   entries: Callable[[int, bool], Entries]) -> str:
    """"" if the process images SOEM sized (`config_map`) of the CoE slaves at `positions`
    (0-based) hold the PDOs their CoE assignments map (`entries(position, output)`: the
    mapping as the master read it), else what differs. SOEM reads each
    mapping once; when a mailbox reply is lost (a host stalled past SOEM's mailbox timeout) it
    sizes an image short, which the slave then refuses on its way to SAFE_OP (AL 0x001D or
    0x001E)."""
    for position in sorted(positions):
        slave = slaves[position]
        for output, image in ((True, slave.output), (False, slave.input)):
            bits = sum(b for _, _, b in entries(position, output))
            if (bits + 7) // 8 != len(image):
                return (f"slave {position + 1} ({slave.name}): SOEM sized its "
                        f"{'output' if output else 'input'} image {len(image)} bytes, its CoE "
                        f"mapping holds {bits} bits")
    return ""


def startup_hook(interface: str, slave: object, position: int, spec: SlaveSpec
                 ) -> Callable[[int], None]:
    """The slave's `config_func`: its CoE start-up writes in order, then each object written
    read back (the last value written to it); a refusal or a difference raises `BackendError`."""
    where = _slave_text(interface, position, spec.name)

    def failed(what: str, write: CoeWrite, exc: Exception) -> BackendError:
        return BackendError(f"{where}: CoE {what} {write.object} = {write.value:g} "
                            f"({write.type}) refused: {_why(exc)}")

    def hook(_: int) -> None:
        final: dict[str, CoeWrite] = {}
        for write in spec.startup:
            try:
                slave.sdo_write(*parse_object(write.object), write.data())  # type: ignore
            except _errors() as exc:
                raise failed("write", write, exc) from None
            final[write.object] = write
        for write in final.values():
            try:
                got = _read(slave, *parse_object(write.object), len(write.data()))
            except _errors() as exc:
                raise failed("read back", write, exc) from None
            if got[:len(write.data())] != write.data():
                raise BackendError(f"{where}: CoE {write.object} reads back "
                                   f"{write.decode(got)!r}, expected {write.value:g}: the "
                                   f"terminal did not take the setting")
    return hook


def record(interface: str, slaves: list, specs: list[SlaveSpec]) -> str:
    """The `record` objects of every slave, read now: `slave 2 (EL3356): 0x8000:24=5 ...; ..`."""
    parts = []
    for position, spec in enumerate(specs):
        values = []
        for read in spec.record:
            try:
                data = _read(slaves[position], *parse_object(read.object))
            except _errors() as exc:
                raise BackendError(f"{_slave_text(interface, position, spec.name)}: CoE read "
                                   f"{read.object} ({read.type}) refused: {_why(exc)}") from None
            values.append(f"{read.object}={read.decode(data):.6g}")
        if values:
            parts.append(f"slave {position + 1} ({spec.name}): " + " ".join(values))
    return "; ".join(parts)


def dac_safe_state(interface: str, slave: object, position: int, spec: SlaveSpec,
                   drive: SignalSpec) -> str:
    """The DAC's output outside OP and on watchdog, read from the terminal (its settings persist
    in its EEPROM, whatever an earlier tool wrote): an EL41x2 whose watchdog is disabled, or
    whose safe output is not 0 V of drive, raises `BackendError`; returns what it puts out, e.g.
    `manufacturer default, count 0 = +0 V of drive`. Other DACs: "" (not known here)."""
    if not EL41X2.match(spec.name):
        return ""
    features, default = dac_safe_state_objects(drive)
    where = _slave_text(interface, position, spec.name)
    try:
        disabled, enabled = (_read(slave, features, sub, 1)[0] for sub in (0x01, 0x02))
        user = struct.unpack("<h", _read(slave, default, 0x00, 2)[:2])[0]
    except _errors() as exc:
        raise BackendError(f"{where}: cannot read its safe state ({features:#06x}, "
                           f"{default:#06x}) over CoE: {_why(exc)}") from None
    if disabled:
        raise BackendError(f"{where}: its watchdog is disabled ({features:#06x}:01 = 1, "
                           f"\"disable watchdog timer to set output\"): the drive would stay at "
                           f"its last value if the master stopped; set {features:#06x}:01 = 0 "
                           f"in the bus file's startup")
    count, what = (user, "user default") if enabled else (0, "manufacturer default")
    volts = drive.value(count)
    if abs(volts) > abs(drive.scale) / 2:
        raise BackendError(f"{where}: its safe output ({what}, count {count}) is {volts:+.4g} V "
                           f"of drive, not 0 V; set its user default in the bus file's startup "
                           f"({features:#06x}:02 = 1, {default:#06x}:00 = {drive.count(0.0)})")
    return f"{what}, count {count} = {volts:+.4g} V of drive"

