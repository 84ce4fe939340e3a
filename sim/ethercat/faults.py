"""Fault injection for the emulated segment (tests and demos), counted in process-data frames.

Frame k is the k-th frame with a logical datagram (0-based) since the emulator started. Faults:
- `lose`: the reply of frame k is not sent (lost on the way back: the slaves did process it), with
  `probability` per frame and/or for `count` frames from `at`;
- `pull`: from frame `at` on, slave `slave` (1-based) and all after it are unreachable (a cable
  pull: nothing passes beyond slave - 1, which returns the frame);
- `safeop`: at frame `at`, slave `slave` falls to SAFE_OP with the error flag and AL status `code`;
- `late`: the replies of `count` frames from `at` are sent `delay_us` late;
- `mute`: no reply to any frame for `ms` milliseconds from the first frame received (a link still
  coming up: the master's bus scan loses its frames, whatever SOEM resends meanwhile);
- `status`: bit `bit` of byte `byte` of slave `slave`'s input image is set for `count` frames
  from `at` (a terminal's status bit: the EL3356's "data invalid" is byte 0, bit 3);
- `preset`: CoE object `index`:`sub` of slave `slave` holds `value` from the start (a setting an
  earlier tool stored in the terminal's EEPROM, e.g. an EL41x2 with its watchdog disabled);
- `stuck`: slave `slave` acknowledges SDO writes of `index`:`sub` but keeps its value (a setting
  the terminal does not take: only a read-back shows it);
- `smlost`: the first `count` writes that configure slave `slave`'s sync manager `sm` (2 outputs,
  3 inputs) are not taken, as if lost on the way (SOEM's `config_map` does not check these
  writes' working counter): the slave then refuses SAFE_OP (0x001D outputs, 0x001E inputs).
On the command line a fault is `KIND:key=value,...`, e.g. `lose:probability=0.001`,
`lose:at=500,count=20`, `pull:slave=3,at=1000`, `safeop:slave=4,at=1000,code=0x1A`,
`late:delay_us=1500,at=800,count=3`, `mute:ms=40`, `status:slave=2,byte=0,bit=3,at=500,count=20`,
`preset:slave=4,index=0x4061,sub=1,value=1`, `stuck:slave=2,index=0x8000,sub=0x24`,
`smlost:slave=4,sm=2`.
"""

from __future__ import annotations

import random
from typing import Annotated, Literal

from pydantic import Field, TypeAdapter, ValidationError

from sim.ethercat.coe import ObjectDictionary, SdoAbort
from sim.ethercat.esc import SM0, SlaveController
from sim.ethercat.segment import Segment
from sim.ethercat.sii import INPUT_SM_START
from sim.schema.configfile import StrictModel
from sim.schema.ethercat import SAFE_OP

__all__ = ["Fault", "FaultError", "FaultInjector", "LateReplies", "LoseFrames",
           "LostSyncManagerWrite", "MuteStart", "PresetObject", "PullCable", "SlaveError",
           "StatusBit", "StuckObject", "parse_fault"]

Frame = Annotated[int, Field(ge=0)]


class FaultError(ValueError):
    """A fault specification that cannot be used; the message names the key."""


class LoseFrames(StrictModel):
    """Replies lost: with `probability` per frame, and `count` frames from frame `at`."""

    kind: Literal["lose"] = "lose"
    probability: Annotated[float, Field(ge=0, le=1)] = 0.0
    at: Frame | None = None
    count: Annotated[int, Field(ge=1)] = 1


class PullCable(StrictModel):
    """From frame `at` on, slave `slave` (1-based) and all after it are unreachable."""

    kind: Literal["pull"] = "pull"
    slave: Annotated[int, Field(ge=1)]
    at: Frame = 0


class SlaveError(StrictModel):
    """At frame `at`, slave `slave` (1-based) falls to SAFE_OP + error with AL status `code`."""

    kind: Literal["safeop"] = "safeop"
    slave: Annotated[int, Field(ge=1)]
    at: Frame = 0
    code: Annotated[int, Field(ge=0, le=0xFFFF)] = 0x001A


class LateReplies(StrictModel):
    """The replies of `count` frames from frame `at` are sent `delay_us` late."""

    kind: Literal["late"] = "late"
    delay_us: Annotated[float, Field(gt=0, le=1e6)]
    at: Frame = 0
    count: Annotated[int, Field(ge=1)] = 1


class MuteStart(StrictModel):
    """No reply to any frame for `ms` milliseconds from the first frame received."""

    kind: Literal["mute"] = "mute"
    ms: Annotated[float, Field(gt=0, le=60_000)]


class StatusBit(StrictModel):
    """Bit `bit` of byte `byte` of slave `slave`'s inputs set for `count` frames from `at`."""

    kind: Literal["status"] = "status"
    slave: Annotated[int, Field(ge=1)]
    byte: Annotated[int, Field(ge=0)] = 0
    bit: Annotated[int, Field(ge=0, le=7)]
    at: Frame = 0
    count: Annotated[int, Field(ge=1)] = 1


class PresetObject(StrictModel):
    """CoE object `index`:`sub` of slave `slave` (1-based) holds `value` from the start."""

    kind: Literal["preset"] = "preset"
    slave: Annotated[int, Field(ge=1)]
    index: Annotated[int, Field(ge=0, le=0xFFFF)]
    sub: Annotated[int, Field(ge=0, le=0xFF)]
    value: float


class StuckObject(StrictModel):
    """Slave `slave` (1-based) acknowledges writes of `index`:`sub` and keeps its value."""

    kind: Literal["stuck"] = "stuck"
    slave: Annotated[int, Field(ge=1)]
    index: Annotated[int, Field(ge=0, le=0xFFFF)]
    sub: Annotated[int, Field(ge=0, le=0xFF)]


class LostSyncManagerWrite(StrictModel):
    """The first `count` writes configuring slave `slave`'s sync manager `sm` are not taken."""

    kind: Literal["smlost"] = "smlost"
    slave: Annotated[int, Field(ge=1)]
    sm: Literal[2, 3] = 2
    count: Annotated[int, Field(ge=1)] = 1


def _apply_sm(fault: LostSyncManagerWrite, esc: SlaveController) -> None:
    """Wrap the slave's register writes: a write that sets (nonzero) its SM `sm`'s 8 registers
    is dropped `count` times (SOEM's clearing of every SM at INIT writes zeros: taken)."""
    write, start, left = esc._write, SM0 + 8 * fault.sm, [fault.count]

    def lost(ado: int, data: bytes | bytearray) -> None:
        if left[0] and ado <= start and ado + len(data) >= start + 8 \
                and any(data[start - ado:start - ado + 8]):
            left[0] -= 1
            return
        write(ado, data)

    esc._write = lost  # type: ignore[method-assign]


def _apply_coe(fault: PresetObject | StuckObject, od: ObjectDictionary) -> None:
    """The CoE fault on the slave's dictionary (FaultError naming the object if it has none)."""
    try:
        entry = od.entry(fault.index, fault.sub)
    except SdoAbort as exc:
        raise FaultError(f"fault {fault.kind}: slave {fault.slave} has no object "
                         f"0x{fault.index:04X}:{fault.sub:02X} ({exc})") from None
    if isinstance(fault, PresetObject):
        entry.value = fault.value if isinstance(entry.value, float) else int(fault.value)
        for listener in od.listeners:
            listener(fault.index, fault.sub)
        return
    download = od.download

    def acknowledged_not_kept(index: int, sub: int, data: bytes) -> None:
        if (index, sub) == (fault.index, fault.sub):
            entry.decode(data)  # a well-formed write is acknowledged
            return
        download(index, sub, data)

    od.download = acknowledged_not_kept  # type: ignore[method-assign]


AnyFault = (LoseFrames | PullCable | SlaveError | LateReplies | MuteStart | StatusBit
            | PresetObject | StuckObject | LostSyncManagerWrite)
Fault = Annotated[AnyFault, Field(discriminator="kind")]
_FAULT = TypeAdapter(Fault)


def parse_fault(text: str) -> AnyFault:
    """`KIND:key=value,...` -> a fault; `FaultError` names the bad part."""
    kind, _, rest = text.partition(":")
    data: dict[str, object] = {"kind": kind.strip()}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq:
            raise FaultError(f"fault {text!r}: expected key=value, got {item!r}")
        try:
            data[key.strip()] = int(value, 0)
        except ValueError:
            try:
                data[key.strip()] = float(value)
            except ValueError:
                raise FaultError(f"fault {text!r}: {key.strip()}: expected a number, "
                                 f"got {value!r}") from None
    try:
        return _FAULT.validate_python(data)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        where = ".".join(str(p) for p in err["loc"]) or "kind"
        raise FaultError(f"fault {text!r}: {where}: {err['msg']}") from None


class FaultInjector:
    """Applies `faults` to `segment`, frame by frame; lost frames drawn from `seed`."""

    def __init__(self, faults: list[AnyFault], segment: Segment, seed: int = 0) -> None:
        n = len(segment.slaves)
        for f in faults:
            if isinstance(f, PullCable | SlaveError | StatusBit | PresetObject | StuckObject
                          | LostSyncManagerWrite) and f.slave > n:
                raise FaultError(f"fault {f.kind}: slave: expected a position in 1..{n}, "
                                 f"got {f.slave}")
            if isinstance(f, PresetObject | StuckObject):
                _apply_coe(f, segment.slaves[f.slave - 1].od)
            if isinstance(f, LostSyncManagerWrite):
                _apply_sm(f, segment.slaves[f.slave - 1])
        self.faults = faults
        self.segment = segment
        self._rng = random.Random(seed)
        self._lose_p = [f.probability for f in faults if isinstance(f, LoseFrames) and
                        f.probability > 0]
        self.applied: list[str] = []
        self._next = 0  # the first frame index whose starting faults are not applied yet
        self._mute_s = sum(f.ms for f in faults if isinstance(f, MuteStart)) * 1e-3
        self._status = [f for f in faults if isinstance(f, StatusBit)]
        self._first_frame_s: float | None = None

    def before(self, frame_index: int) -> None:
        """Apply the faults that start at process-data frames up to `frame_index` (each once)."""
        first, self._next = self._next, max(self._next, frame_index + 1)
        for s in self._status:
            slave = self.segment.slaves[s.slave - 1]
            address = INPUT_SM_START + s.byte
            if s.at <= frame_index < s.at + s.count:
                slave.mem[address] |= 1 << s.bit
            elif frame_index == s.at + s.count:
                slave.mem[address] &= ~(1 << s.bit) & 0xFF
        for f in self.faults:
            if not isinstance(f, PullCable | SlaveError) or not first <= f.at <= frame_index:
                continue
            if isinstance(f, PullCable):
                self.segment.pull_cable(f.slave - 1)
                self.applied.append(f"pull before slave {f.slave} at frame {frame_index}")
            else:
                self.segment.slaves[f.slave - 1].fall(SAFE_OP, f.code)
                self.applied.append(f"slave {f.slave} to SAFE_OP + error 0x{f.code:04X} at "
                                    f"frame {frame_index}")

    def mute(self, now_s: float) -> bool:
        """True if a frame received at `now_s` (monotonic, s) gets no reply (any kind)."""
        if not self._mute_s:
            return False
        if self._first_frame_s is None:
            self._first_frame_s = now_s
        return now_s - self._first_frame_s < self._mute_s

    def lose(self, frame_index: int) -> bool:
        """True if the reply of process-data frame `frame_index` is lost."""
        for f in self.faults:
            if isinstance(f, LoseFrames) and f.at is not None and \
                    f.at <= frame_index < f.at + f.count:
                return True
        return any(self._rng.random() < p for p in self._lose_p)

    def delay_s(self, frame_index: int) -> float:
        """How late the reply of process-data frame `frame_index` is sent, s."""
        return sum(f.delay_us * 1e-6 for f in self.faults if isinstance(f, LateReplies)
                   and f.at <= frame_index < f.at + f.count)
