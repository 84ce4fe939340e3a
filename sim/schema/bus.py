"""Rig bus files (`configs/rig/*.yaml`): a rig's EtherCAT segment -> a validated `BusConfig`.

One file describes one rig's bus for both ends: the master (`rig.backends.ethercat`) checks the
slaves it finds against `slaves`, decodes `signals` with their calibration and runs the cycle with
the timing keys; the emulator (`python -m sim.ethercat`) emulates `slaves` and inverts the same
calibration to put the plant's force and displacement into the input images and to read the drive
from the DAC's output image. `docs/ethercat.md` describes every key.

A slave may carry CoE settings: `startup`, writes the master makes in PRE-OP before it reads the
PDO mapping (pysoem's `config_func`), each read back; `record`, objects read at bring-up into the
run's start record (e.g. a load cell's rated output and nominal load).

A signal's value in SI is `count * scale + offset`, `count` being the raw entry at `byte_offset` of
the slave's input image (force, displacement) or output image (drive), little-endian. A `counter`
signal (an incremental encoder) wraps within a run: the master unwraps it.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from sim.schema.configfile import KeyProblems, StrictModel, load_model

__all__ = ["COE_TYPES", "ENTRY_TYPES", "BusConfig", "CoeRead", "CoeWrite", "Offsets",
           "SetCounterSpec", "SignalSpec", "Signals", "SlaveSpec", "StatusBit",
           "dac_safe_state_objects", "fixed_outputs", "load_bus", "parse_object", "pdo_offsets"]

ENTRY_TYPES: dict[str, str] = {"u8": "<B", "s8": "<b", "u16": "<H", "s16": "<h", "u32": "<I",
                               "s32": "<i"}
"""Process-data entry types -> `struct` formats (little-endian, as on the wire)."""

U32 = Annotated[int, Field(ge=0, le=0xFFFFFFFF)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
COE_TYPES: dict[str, str] = {**ENTRY_TYPES, "f32": "<f"}
"""CoE value types of a start-up write -> `struct` formats."""
ObjectRef = Annotated[str, Field(pattern=r"^0x[0-9A-Fa-f]{4}:[0-9A-Fa-f]{2}$")]


def parse_object(text: str) -> tuple[int, int]:
    """`"0x8000:24"` -> (0x8000, 0x24)."""
    index, sub = text.split(":")
    return int(index, 16), int(sub, 16)


CoeType = Literal["u8", "s8", "u16", "s16", "u32", "s32", "f32"]


class CoeRead(StrictModel):
    """One CoE object read: `object` as `0xIIII:SS` (hex index and subindex) and its type."""

    object: ObjectRef
    type: CoeType

    def decode(self, data: bytes) -> int | float:
        """The value of the bytes read."""
        return struct.unpack(COE_TYPES[self.type], data[:struct.calcsize(COE_TYPES[self.type])])[0]


class CoeWrite(CoeRead):
    """One CoE write: object, type and the value written."""

    value: Finite

    @model_validator(mode="after")
    def _fits(self) -> CoeWrite:
        try:
            self.data()
        except (struct.error, OverflowError):
            raise KeyProblems([(("value",), f"expected a value of type {self.type}",
                                self.value)]) from None
        return self

    def data(self) -> bytes:
        """The bytes written (little-endian)."""
        value = self.value if self.type == "f32" else int(self.value)
        if self.type != "f32" and value != self.value:
            raise struct.error("not an integer")
        return struct.pack(COE_TYPES[self.type], value)


class SlaveSpec(StrictModel):
    """An expected slave: its name (SII string 1, e.g. "EL3356"), vendor id, product code and
    optionally revision; the master refuses a bus where any of them differs."""

    name: Annotated[str, Field(min_length=1)]
    vendor_id: U32
    product_code: U32
    revision: U32 | None = None
    startup: list[CoeWrite] = Field(default_factory=list)
    record: list[CoeRead] = Field(default_factory=list)
    outputs: list[CoeWrite] = Field(default_factory=list)
    """Process-data outputs the master holds at a fixed value from bring-up on, each placed by
    its object in the mapping read over CoE (e.g. the EL3356's "Disable calibration" 0x7000:02)."""


Offsets = dict[tuple[int, int], tuple[int, int]]
"""(index, subindex) of a mapped object -> (bit offset in the image, bit length)."""


def pdo_offsets(entries: list[tuple[int, int, int]]) -> Offsets:
    """Where each object of a process image sits: `entries` are the assigned PDOs' entries in
    image order, (index, subindex, bits) each (padding: index 0, not kept)."""
    out: Offsets = {}
    bit = 0
    for index, subindex, bits in entries:
        if index:
            out[(index, subindex)] = (bit, bits)
        bit += bits
    return out


def _place(where: str, obj: str, offsets: Offsets, bits: int | None) -> int:
    """The bit offset of `obj` in `offsets` (ValueError naming `where` if it is not mapped, or
    mapped with another bit length than `bits`)."""
    key = parse_object(obj)
    if key not in offsets:
        mapped = ", ".join(f"0x{i:04X}:{s:02X}" for i, s in sorted(offsets)) or "none"
        raise ValueError(f"{where}: {obj} is not in the slave's process image (mapped: "
                         f"{mapped})")
    bit, length = offsets[key]
    if bits is not None and length != bits:
        raise ValueError(f"{where}: {obj} is mapped with {length} bits, the type has {bits}")
    return bit


def fixed_outputs(writes: list[CoeWrite], offsets: Offsets, size: int, where: str) -> bytes:
    """An output image of `size` bytes with each of `writes` at its object's place in `offsets`
    (its low bits, as many as the object is mapped with); ValueError naming `where` and the
    object if it is not mapped or its value does not fit."""
    image = 0
    for w in writes:
        bit = _place(where, w.object, offsets, None)
        length = offsets[parse_object(w.object)][1]
        value = int(w.value)
        if not 0 <= value < 1 << length:
            raise ValueError(f"{where}: {w.object}: expected a value of {length} bits, got "
                             f"{w.value:g}")
        image |= value << bit
    return image.to_bytes(size, "little")


class StatusBit(StrictModel):
    """A status bit of the signal's slave, set: the cycle is bad, named (e.g. the EL3356's
    "data invalid"). Where: `object` (`0x6000:04`, found in the PDO mapping the master reads) or
    `byte_offset` and `bit` (0-7) in the slave's input image."""

    name: Annotated[str, Field(min_length=1)]
    object: ObjectRef | None = None
    byte_offset: Annotated[int, Field(ge=0)] | None = None
    bit: Annotated[int, Field(ge=0, le=7)] | None = None

    @model_validator(mode="after")
    def _where(self) -> StatusBit:
        if (self.object is None) == (self.byte_offset is None or self.bit is None):
            raise KeyProblems([(("object",), "expected either object or byte_offset and bit",
                                self.object)])
        return self

    def place(self, offsets: Offsets | None, where: str) -> tuple[int, int]:
        """(byte, bit) in the input image (`offsets`: the slave's mapping, when read)."""
        if self.object is None:
            assert self.byte_offset is not None and self.bit is not None
            return self.byte_offset, self.bit
        if offsets is None:
            raise ValueError(f"{where}: {self.object}: the slave's PDO mapping is not known "
                             f"(no CoE): give byte_offset and bit")
        bit = _place(where, self.object, offsets, 1)
        return bit // 8, bit % 8


class SetCounterSpec(StrictModel):
    """The counter set at bring-up, before the first cycle (EL5101 "set counter"): the output bit
    `request` (0x7010:03) raised with `count` in the output entry `value` (0x7010:11) until the
    input bit `done` (0x6010:03) acknowledges it, then dropped; the run's displacement then starts
    at `count` x scale + offset whatever the counter held before."""

    request: ObjectRef
    value: ObjectRef
    done: ObjectRef
    count: Annotated[int, Field(ge=0)] = 0


class SignalSpec(StrictModel):
    """One process-data entry and its calibration: SI value = count * scale + offset.

    `slave` is the slave's 1-based position or its (unique) name; the entry is its mapped
    `object` (`0x6000:11`: where it sits is read from the PDO mapping, never typed) or sits at
    `byte_offset` in the slave's image. For the drive, `range` limits the counts (saturation;
    default: the type's range).
    """

    slave: Annotated[int, Field(ge=1)] | str
    object: ObjectRef | None = None
    byte_offset: Annotated[int, Field(ge=0)] | None = None
    type: Literal["u8", "s8", "u16", "s16", "u32", "s32"]
    scale: Finite
    offset: Finite = 0.0
    unit: str
    counter: bool = False
    range: tuple[int, int] | None = None
    status: list[StatusBit] = Field(default_factory=list)  # inputs only
    set_counter: SetCounterSpec | None = None  # a counter input only

    @model_validator(mode="after")
    def _values(self) -> SignalSpec:
        problems: list[tuple[tuple[str | int, ...], str, object]] = []
        if (self.object is None) == (self.byte_offset is None):
            problems.append((("object",), "expected either object or byte_offset", self.object))
        if self.scale == 0:
            problems.append((("scale",), "expected a non-zero scale (unit per count)", self.scale))
        lo, hi = self.type_range()
        if self.range is not None:
            r0, r1 = self.range
            if not lo <= r0 < r1 <= hi:
                problems.append((("range",), f"expected lo < hi within the {self.type} range "
                                 f"[{lo}, {hi}]", list(self.range)))
        if self.set_counter is not None and not self.counter:
            problems.append((("set_counter",), "expected a counter (counter: true)",
                             self.set_counter.request))
        if self.set_counter is not None and self.set_counter.count > hi:
            problems.append((("set_counter", "count"), f"expected a count within [0, {hi}]",
                             self.set_counter.count))
        if problems:
            raise KeyProblems(problems)
        return self

    def type_range(self) -> tuple[int, int]:
        """Smallest and largest count of the entry's type."""
        bits = 8 * self.size
        return (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if self.type[0] == "s" else \
            (0, (1 << bits) - 1)

    @property
    def size(self) -> int:
        """Bytes of the entry."""
        return struct.calcsize(ENTRY_TYPES[self.type])

    @property
    def format(self) -> str:
        """`struct` format of the entry."""
        return ENTRY_TYPES[self.type]

    def place(self, key: str, offsets: Offsets | None, image_bytes: int, where: str) -> int:
        """The entry's byte offset in a process image of `image_bytes` (`offsets`: the slave's
        mapping, None if not known; `where` names the image); ValueError naming the key."""
        if self.object is None:
            assert self.byte_offset is not None
            byte = self.byte_offset
        elif offsets is None:
            raise ValueError(f"signals.{key}: {self.object}: the PDO mapping of {where} is not "
                             f"known (no CoE): give byte_offset")
        else:
            bit = _place(f"signals.{key}", self.object, offsets, 8 * self.size)
            if bit % 8:
                raise ValueError(f"signals.{key}: {self.object} starts at bit {bit % 8} of a "
                                 f"byte; expected a whole byte")
            byte = bit // 8
        if byte + self.size > image_bytes:
            raise ValueError(f"signals.{key}: expected byte offset + {self.size} <= "
                             f"{image_bytes} ({where}), got byte offset {byte}")
        return byte

    def count_range(self) -> tuple[int, int]:
        """The counts the entry may take: `range` or the type's range."""
        return self.range if self.range is not None else self.type_range()

    def value(self, count: int) -> float:
        """SI value of a raw count."""
        return count * self.scale + self.offset

    def count(self, value: float) -> int:
        """Nearest count of an SI value, saturated to `count_range()` (a counter wraps instead)."""
        c = round((value - self.offset) / self.scale) if math.isfinite(value) else 0
        lo, hi = self.type_range()
        if self.counter:
            return (c - lo) % (hi - lo + 1) + lo
        lo, hi = self.count_range()
        return min(max(c, lo), hi)


InputName = Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_-]*$", max_length=64)]


class Signals(StrictModel):
    """Which entries carry the measured force (N), the measured displacement (m) and the drive
    (V) to the exciter's amplifier, and the other inputs by name (a response sensor's terminal
    input, e.g. an EL3102 channel from an accelerometer's conditioner): a campaign's channel
    with `input: NAME` reads `inputs[NAME]` (its `unit`: the channel's SI unit)."""

    force: SignalSpec
    displacement: SignalSpec
    drive: SignalSpec
    inputs: dict[InputName, SignalSpec] = Field(default_factory=dict)

    def spec(self, key: str) -> SignalSpec:
        """`force`, `displacement`, `drive`, or `inputs[key]`."""
        return getattr(self, key) if key in ("force", "displacement", "drive") \
            else self.inputs[key]

    def names(self) -> list[str]:
        """Every signal's key: the three of the rig, then the inputs'."""
        return ["force", "displacement", "drive", *self.inputs]


def dac_safe_state_objects(drive: SignalSpec) -> tuple[int, int]:
    """(feature bits, user default output) objects of the EL41x2 channel `drive` is on: 0x4061 /
    0x4063 for channel 1, 0x40A1 / 0x40A3 for channel 2 (el41xx/1852591627): :01 "disable
    watchdog timer to set output", :02 "enable user default output", the default at :00."""
    channel_2 = (parse_object(drive.object)[1] == 2 if drive.object is not None
                 else (drive.byte_offset or 0) >= 2)
    return (0x40A1, 0x40A3) if channel_2 else (0x4061, 0x4063)


class BusConfig(StrictModel):
    """A rig's EtherCAT segment: master interface, expected slaves in bus order, signal map and
    cycle timing (s, us, ms as named)."""

    interface: Annotated[str, Field(min_length=1, max_length=15)]
    cycle_s: Annotated[float, Field(gt=0, le=0.1, allow_inf_nan=False)] = 1e-3
    receive_timeout_us: Annotated[int, Field(ge=50, le=1_000_000)] = 700
    watchdog_ms: Annotated[float, Field(gt=0, le=6000, allow_inf_nan=False)] = 100.0
    max_bad_cycles: Annotated[int, Field(ge=1)] = 10
    state_check_cycles: Annotated[int, Field(ge=1)] = 500
    slaves: list[SlaveSpec] = Field(min_length=1)
    signals: Signals

    @model_validator(mode="after")
    def _refs(self) -> BusConfig:
        problems: list[tuple[tuple[str | int, ...], str, object]] = []
        for key in self.signals.names():
            ref = self.signals.spec(key).slave
            where = ("signals", key) if key in ("force", "displacement", "drive") \
                else ("signals", "inputs", key)
            try:
                self.slave_index(ref)
            except ValueError as exc:
                problems.append(((*where, "slave"), str(exc), ref))
        for key in ("force", "displacement", "drive"):
            if key in self.signals.inputs:
                problems.append((("signals", "inputs", key), f"{key!r} is the rig's own signal "
                                 "(signals." + key + "); name the input otherwise", key))
        if not problems:
            problems += self._safe_state_problems()
        if problems:
            raise KeyProblems(problems)
        return self

    def _safe_state_problems(self) -> list[tuple[tuple[str | int, ...], str, object]]:
        """The DAC outside OP and on watchdog puts out its manufacturer default, count 0 (the
        EL41x2's 0 V), unless a user default is set over CoE (EL41x2: "enable user default
        output" 0x4061:02 / 0x40A1:02 = 1 and the default 0x4063:00 / 0x40A3:00, channel 1 / 2):
        a bus file whose count 0 is not 0 V of drive must set it to the count of 0 V."""
        d = self.signals.drive
        features, default = dac_safe_state_objects(d)
        index = self.slave_index(d.slave)
        writes = {parse_object(w.object): w.value for w in self.slaves[index].startup}
        if writes.get((features, 0x01)):
            return [(("slaves", index, "startup"), f"{features:#06x}:01 = 1 disables the DAC's "
                     f"watchdog: its output would stay at the last drive when the master stops "
                     f"(EL41x2 \"disable watchdog timer to set output\"); refused", 1)]
        if abs(d.value(0)) <= abs(d.scale) / 2:
            return []
        if writes.get((features, 0x02)) == 1 and writes.get((default, 0x00)) == d.count(0.0):
            return []
        return [(("signals", "drive"), f"the DAC's safe state (count 0 outside OP and on "
                 f"watchdog) is {d.value(0):+.4g} V of drive here, not 0 V: set its user default "
                 f"in the slave's startup ({features:#06x}:02 = 1, {default:#06x}:00 = "
                 f"{d.count(0.0)}) or calibrate count 0 as 0 V", d.offset)]

    def timing_notes(self) -> list[str]:
        """What the timing keys cost a paced loop, for `rig bus check` and the run's start: a
        `receive_timeout_us` at or above the period lets one lost frame hold the loop more than
        a cycle (the pacer then runs the next cycles back to back to catch up, each counted
        late). Right for a test segment on a loaded host, where only replies later than that
        count as lost; a rig keeps it below the period."""
        if self.receive_timeout_us < self.cycle_s * 1e6:
            return []
        return [f"receive_timeout_us {self.receive_timeout_us} is not below the cycle period "
                f"{self.cycle_s * 1e6:g} us: a lost frame holds the loop for "
                f"{self.receive_timeout_us / (self.cycle_s * 1e6):.3g} cycles"]

    def slave_index(self, ref: int | str) -> int:
        """0-based position of the slave `ref` (1-based position or unique name)."""
        names = [s.name for s in self.slaves]
        if isinstance(ref, int):
            if ref > len(names):
                raise ValueError(f"expected a slave position in 1..{len(names)}")
            return ref - 1
        if names.count(ref) != 1:
            raise ValueError(f"expected the name of exactly one slave in {names} "
                             f"(or a 1-based position)")
        return names.index(ref)

    def drive_limit_v(self) -> float:
        """Largest |drive| reachable in both directions, V (the smaller end of the DAC range)."""
        d = self.signals.drive
        lo, hi = d.count_range()
        return min(abs(d.value(lo)), abs(d.value(hi)))


def load_bus(path: str | Path) -> BusConfig:
    """Read a rig bus file; `ConfigError` names file, line, key and value of every problem."""
    return load_model(path, BusConfig)
