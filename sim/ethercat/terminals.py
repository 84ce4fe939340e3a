"""The emulated terminals: Beckhoff EK1100, EL3356, EL3102, EL5101, EL4132, EL4102.

Each terminal is its identity, every PDO it offers, its default PDO assignment and its own CoE
objects, as Beckhoff documents them (sources in docs/ethercat.md, "The terminals and their
sources"); what the entries mean for the rig (force, displacement, drive) is the rig bus file's
signal map, not the terminal. The couplers have no mailbox; every I/O terminal has one (CoE:
SOEM reads the PDO mapping from 0x1C12/0x1C13 and the mapping objects).

- EL3356: 0x1A00 "RMB Status" (the status bits of 0x6000), 0x1A01 "RMB Value (INT32)"
  (0x6000:11), 0x1A02 "RMB Value (Real)" (0x6000:12, excludes 0x1A01); 0x1600 "RMB Control";
  settings 0x8000 (filter on by default, FIR 50 Hz; rated output, nominal load, zero balance,
  gravity, scale factor, gain, tare; the self-calibration interval).
- EL5101 (current firmware): default "Standard 16 Bit (MDP 511)": 0x1A03 "ENC Status compact"
  (16 status bits of 0x6010, the 16-bit counter 0x6010:11 and latch 0x6010:12: 6 bytes) and
  0x1602 "ENC Control compact" (4 bytes); the legacy (MDP 510) 0x1A00 (u8 status, u16 counter,
  u16 latch: 5 bytes) and 0x1600 by assignment; 0x1A04/0x1603 the 32-bit ones; settings 0x8010.
- EL4132 / EL4102: 0x1600 / 0x1601 one INT16 each (0x6411:01 / :02); feature bits 0x4061 /
  0x40A1 with "enable user default output", user default outputs 0x4063 / 0x40A3. Outside OP
  and on watchdog expiry the outputs are the manufacturer's default, 0 V, or the user default
  where it is enabled (`safe_outputs`).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field

from sim.ethercat.coe import BOOL, INT16, INT32, REAL32, RW, UINT8, UINT16, CoeObject, Entry
from sim.ethercat.coe import DataType as CoeType
from sim.ethercat.load_cell import FILTER_SETTINGS
from sim.ethercat.sii import Pdo, PdoEntry, build_sii

__all__ = ["BECKHOFF", "CATALOGUE", "DEVICE_TYPE_MDP", "LOAD_CELL_CAPACITY_N",
           "LOAD_CELL_RATED_MV_V", "MAILBOX_BYTES", "Terminal", "TerminalError",
           "el3356_weight", "safe_outputs", "terminal_for"]

BECKHOFF = 0x00000002
"""Beckhoff's EtherCAT vendor id."""
MAILBOX_BYTES = 128
"""Length of each mailbox (SM0 out at 0x1000, SM1 in at 0x1080; `sim.ethercat.sii`)."""
DEVICE_TYPE_MDP = 0x00001389
"""0x1000's low word: 5001, the modular device profile Beckhoff's terminals use. Its high word
(the module profile) is not known for these terminals and is 0 here."""


class TerminalError(ValueError):
    """No emulation of the requested slave."""


ObjectsFactory = Callable[[], tuple[CoeObject, ...]]
"""Makes a fresh set of a terminal's own objects (every slave gets its own values)."""


def _no_objects() -> tuple[CoeObject, ...]:
    return ()


@dataclass(frozen=True)
class Terminal:
    """An emulated slave: identity, every PDO it offers (0x16xx outputs, 0x1Axx inputs), its
    default assignment (`rx`: SM2, `tx`: SM3), groups of PDOs that exclude each other, its own
    CoE objects, whether it has a mailbox (CoE) and an application behind its PDI."""

    name: str
    product_code: int
    revision: int
    description: str
    pdos: tuple[Pdo, ...] = ()
    rx: tuple[int, ...] = ()
    tx: tuple[int, ...] = ()
    exclusive: tuple[frozenset[int], ...] = ()
    objects: ObjectsFactory = field(default=_no_objects, compare=False)
    mailbox: bool = True
    vendor_id: int = BECKHOFF
    load_cell_update_s: float | None = None
    """An EL3356's process-data update period, s (0: every cycle); None: not a load cell."""
    pdi: bool = True
    """Whether an application sits behind the ESC's process data interface (every terminal; not
    the coupler): its DL status reads "PDI watchdog reloaded" (bit 1)."""

    def pdo(self, index: int) -> Pdo:
        """The PDO with this index."""
        return next(p for p in self.pdos if p.index == index)

    @property
    def inputs(self) -> tuple[Pdo, ...]:
        """The default input PDOs (SM3)."""
        return tuple(self.pdo(i) for i in self.tx)

    @property
    def outputs(self) -> tuple[Pdo, ...]:
        """The default output PDOs (SM2)."""
        return tuple(self.pdo(i) for i in self.rx)

    @property
    def input_bytes(self) -> int:
        """Size of the default input image (SM3), bytes."""
        return (sum(p.bits for p in self.inputs) + 7) // 8

    @property
    def output_bytes(self) -> int:
        """Size of the default output image (SM2), bytes."""
        return (sum(p.bits for p in self.outputs) + 7) // 8

    def sii(self, serial: int) -> bytes:
        """The SII EEPROM image of this terminal with serial number `serial`."""
        return build_sii(vendor_id=self.vendor_id, product_code=self.product_code,
                         revision=self.revision, serial=serial, name=self.name,
                         inputs=self.inputs, outputs=self.outputs,
                         mailbox_bytes=MAILBOX_BYTES if self.mailbox else 0)


def _e(index: int, sub: int, name: str, dtype: CoeType, bits: int | None = None) -> PdoEntry:
    return PdoEntry(index, sub, name, dtype.code, dtype.bits if bits is None else bits)


def _gap(bits: int) -> PdoEntry:
    return PdoEntry(0, 0, "", 0, bits)


def _bits(index: int, names: dict[int, str], width: int = 16) -> tuple[PdoEntry, ...]:
    """`width` one-bit entries of object `index`, subindex 1.., gaps where `names` has none."""
    return tuple(_e(index, sub, names[sub], BOOL) if sub in names else _gap(1)
                 for sub in range(1, width + 1))


def _settings(index: int, name: str, entries: list[tuple[int, str, CoeType, float]]
              ) -> CoeObject:
    """A settings record: (subindex, name, type, default) each RW; sub 0 the highest."""
    top = max(sub for sub, *_ in entries)
    return CoeObject(index, name, {0: Entry("SubIndex 000", UINT8, top),
                                   **{sub: Entry(text, dtype, value, RW)
                                      for sub, text, dtype, value in entries}})


# -- EL3356 -------------------------------------------------------------------------------------
_RMB_STATUS = {2: "Overrange", 4: "Data invalid", 7: "Error", 8: "Calibration in progress",
               9: "Steady state", 14: "Sync error", 16: "TxPDO Toggle"}
_RMB_CONTROL = {1: "Start calibration", 2: "Disable calibration", 3: "Input freeze", 5: "Tara"}


LOAD_CELL_RATED_MV_V = 2.0
"""The emulated load cell's rated output (bridge ratio at its capacity), mV/V."""
LOAD_CELL_CAPACITY_N = 100.0
"""Its rated capacity, N: the EL3356 measures the bridge ratio force / capacity x rated output."""
STANDARD_GRAVITY = 9.80665


def el3356_weight(value: Callable[[int, int], int | float | str]) -> tuple[float, float]:
    """(counts per mV/V, counts at 0 mV/V) of the EL3356's INT32 value (0x6000:11) from its
    0x8000 settings, as Beckhoff documents the weight calculation (el3356/1975507083): Y_R =
    bridge ratio, mV/V; Y_L = (Y_R - zero balance 0x8000:25) / (rated output 0x8000:23 - zero
    balance) x nominal load 0x8000:24; Y_S = Y_L x scale factor 0x8000:27; Y_G = Y_S x gravity
    0x8000:26 / 9.80665; Y = Y_G x gain 0x8000:21 - tare 0x8000:22. A rated output equal to the
    zero balance gives (0, 0)."""
    rated, load, zero = (float(value(0x8000, s)) for s in (0x23, 0x24, 0x25))
    scale, gravity, gain, tare = (float(value(0x8000, s)) for s in (0x27, 0x26, 0x21, 0x22))
    if rated == zero:
        return 0.0, 0.0
    per_mv_v = load / (rated - zero) * scale * gravity / STANDARD_GRAVITY * gain
    return per_mv_v, -zero * per_mv_v - tare


def _el3356(variant: str, revision: int, update_s: float) -> Terminal:
    """The EL3356 (`variant` "", cycle 10 ms) or a special version ("-0010": cycle-synchronous,
    24 bit, with the mode-1 settings and the control word's "Sample mode")."""
    mode1 = variant == "-0010"
    control = {**_RMB_CONTROL, **({4: "Sample mode"} if mode1 else {})}

    def objects() -> tuple[CoeObject, ...]:
        settings = _settings(0x8000, "RMB Settings", [
            (0x01, "Mode0 enable filter", BOOL, 1),
            *([(0x02, "Mode1 enable filter", BOOL, 1)] if mode1 else []),
            (0x03, "Mode0 enable averager", BOOL, 1),
            *([(0x04, "Mode1 enable averager", BOOL, 1)] if mode1 else []),
            (0x05, "Symmetric reference potential", BOOL, 1),
            (0x11, "Mode0 filter settings", UINT16, 0),  # 0: FIR 50 Hz
            *([(0x12, "Mode1 filter settings", UINT16, 0)] if mode1 else []),
            (0x13, "Dynamic filter change time", UINT16, 10),
            (0x14, "Dynamic filter delta", REAL32, 20.0),
            (0x21, "Gain", REAL32, 1.0), (0x22, "Tare", REAL32, 0.0),
            (0x23, "Nominal characteristic value", REAL32, 2.0),  # mV/V
            (0x24, "Nominal load", REAL32, 5.0), (0x25, "Zero balance", REAL32, 0.0),
            (0x26, "Gravity of earth", REAL32, 9.80665), (0x27, "Scale factor", REAL32, 1000.0),
            (0x28, "Reference load", REAL32, 5.0),
            (0x31, "Calibration interval", UINT16, 1800),  # 100 ms steps: 3 min
            (0x32, "Self-test multiple", UINT16, 10)])
        for sub in (0x11, 0x12):
            if sub in settings.entries:
                settings.entries[sub].highest = FILTER_SETTINGS
        return (settings,)

    return Terminal(
        "EL3356" + variant, 0x0D1C3052, revision,
        "1-channel strain gauge (load cell) input" + (", 24 bit" if mode1 else ""),
        pdos=(Pdo(0x1A00, "RMB Status", _bits(0x6000, _RMB_STATUS)),
              Pdo(0x1A01, "RMB Value (INT32)", (_e(0x6000, 0x11, "Value", INT32),)),
              Pdo(0x1A02, "RMB Value (Real)", (_e(0x6000, 0x12, "Value (Real)", REAL32),)),
              Pdo(0x1600, "RMB Control", _bits(0x7000, control))),
        rx=(0x1600,), tx=(0x1A00, 0x1A01), exclusive=(frozenset({0x1A01, 0x1A02}),),
        objects=objects, load_cell_update_s=update_s)


EL3356 = _el3356("", 0x00190000, 0.010)
EL3356_0010 = _el3356("-0010", 0x0019000A, 0.0)

# -- EL5101 -------------------------------------------------------------------------------------
_ENC_STATUS = {1: "Latch C valid", 2: "Latch extern valid", 3: "Set counter done",
               4: "Counter underflow", 5: "Counter overflow", 6: "Status of input status",
               7: "Open circuit", 8: "Extrapolation stall", 9: "Status of input A",
               10: "Status of input B", 11: "Status of input C", 12: "Status of input gate",
               13: "Status of extern latch", 14: "Sync error", 15: "TxPDO State",
               16: "TxPDO Toggle"}
_ENC_CONTROL = {1: "Enable latch C", 2: "Enable latch extern on positive edge",
                3: "Set counter", 4: "Enable latch extern on negative edge"}
_U32 = CoeType(7, 32, "<I")


def _el5101_objects() -> tuple[CoeObject, ...]:
    return (_settings(0x8010, "ENC Settings", [
        (0x01, "Enable C reset", BOOL, 0), (0x02, "Enable extern reset", BOOL, 0),
        (0x03, "Enable up/down counter", BOOL, 0), (0x04, "Gate polarity", UINT8, 1),
        (0x08, "Disable filter", BOOL, 1), (0x0A, "Enable micro increments", BOOL, 0)]),)


EL5101 = Terminal(
    "EL5101", 0x13ED3052, 0x04000000, "incremental encoder interface",
    pdos=(Pdo(0x1A00, "Inputs", (_e(0x6000, 0x01, "Status", UINT8),
                                 _e(0x6000, 0x02, "Value", UINT16),
                                 _e(0x6000, 0x03, "Latch", UINT16))),
          Pdo(0x1A03, "ENC Status compact", (*_bits(0x6010, _ENC_STATUS),
                                             _e(0x6010, 0x11, "Counter value", UINT16),
                                             _e(0x6010, 0x12, "Latch value", UINT16))),
          Pdo(0x1A04, "ENC Status", (*_bits(0x6010, _ENC_STATUS),
                                     _e(0x6010, 0x11, "Counter value", _U32),
                                     _e(0x6010, 0x12, "Latch value", _U32))),
          Pdo(0x1600, "Outputs", (_e(0x7000, 0x01, "Ctrl", UINT8),
                                  _e(0x7000, 0x02, "Value", UINT16))),
          Pdo(0x1602, "ENC Control compact", (*_bits(0x7010, _ENC_CONTROL, 4), _gap(12),
                                              _e(0x7010, 0x11, "Set counter value", UINT16))),
          Pdo(0x1603, "ENC Control", (*_bits(0x7010, _ENC_CONTROL, 4), _gap(12),
                                      _e(0x7010, 0x11, "Set counter value", _U32)))),
    rx=(0x1602,), tx=(0x1A03,),
    exclusive=(frozenset({0x1A00, 0x1A03, 0x1A04}), frozenset({0x1600, 0x1602, 0x1603})),
    objects=_el5101_objects)


# -- EL41x2 -------------------------------------------------------------------------------------
def _el41x2_objects() -> tuple[CoeObject, ...]:
    out = []
    for features, default in ((0x4061, 0x4063), (0x40A1, 0x40A3)):
        out.append(_settings(features, "Feature bits", [
            (0x01, "Disable watchdog timer", BOOL, 0),
            (0x02, "Enable user default output", BOOL, 0),
            (0x03, "Enable user scale", BOOL, 0)]))
        out.append(CoeObject(default, "User default output",
                             {0: Entry("User default output", INT16, 0, RW)}, code=7))
    return tuple(out)


def _analog_out(name: str, product_code: int, description: str) -> Terminal:
    return Terminal(name, product_code, 0x03FD0000, description,
                    pdos=(Pdo(0x1600, "Channel 1", (_e(0x6411, 0x01, "Output", INT16),)),
                          Pdo(0x1601, "Channel 2", (_e(0x6411, 0x02, "Output", INT16),))),
                    rx=(0x1600, 0x1601), objects=_el41x2_objects)


def safe_outputs(value: Callable[[int, int], int | float | str], channels: int,
                 last: bytes | None = None) -> bytes:
    """An EL41x2's outputs outside OP, per channel: its user default (0x4063 / 0x40A3) where
    "enable user default output" (0x4061:02 / 0x40A1:02) is set, else the manufacturer's 0; after
    a watchdog expiry (`last`: the outputs written last) a channel whose "disable watchdog timer
    to set output" (0x4061:01 / 0x40A1:01) is set keeps its last value instead (el41xx/
    1852591627: "FALSE: The watchdog is active ... the analog output value will be set to either
    the manufacturer's or the user's default value")."""
    counts = []
    for ch in range(channels):
        features, default = (0x4061, 0x4063) if ch == 0 else (0x40A1, 0x40A3)
        if last is not None and value(features, 0x01):
            counts.append(struct.unpack_from("<h", last, 2 * ch)[0])
        else:
            counts.append(int(value(default, 0)) if value(features, 0x02) else 0)
    return struct.pack(f"<{channels}h", *counts)


# -- the catalogue ------------------------------------------------------------------------------
_AI_STATUS = {1: "Underrange", 2: "Overrange", 7: "Error", 16: "TxPDO Toggle"}

CATALOGUE: tuple[Terminal, ...] = (
    Terminal("EK1100", 0x044C2C52, 0x00120000, "EtherCAT coupler", mailbox=False, pdi=False),
    EL3356, EL3356_0010,
    Terminal("EL3102", 0x0C1E3052, 0x00140000, "2-channel analog input +-10 V, 16 bit",
             pdos=tuple(Pdo(0x1A00 + 2 * ch, f"AI Standard Channel {ch + 1}",
                            (*_bits(0x6000 + 0x10 * ch, _AI_STATUS),
                             _e(0x6000 + 0x10 * ch, 0x11, "Value", INT16)))
                        for ch in range(2)),
             tx=(0x1A00, 0x1A02)),
    EL5101,
    _analog_out("EL4132", 0x10243052, "2-channel analog output +-10 V, 16 bit"),
    _analog_out("EL4102", 0x10063052, "2-channel analog output 0-10 V, 16 bit"),
)


def terminal_for(vendor_id: int, product_code: int, revision: int | None = None) -> Terminal:
    """The emulated terminal with this identity: of the variants of one product, the one whose
    revision's low word (Beckhoff: "the special terminal number", -0010 = 0x000A) is
    `revision`'s (the standard one if `revision` is None); `TerminalError` lists the known."""
    variants = [t for t in CATALOGUE if (t.vendor_id, t.product_code) == (vendor_id, product_code)]
    special = 0 if revision is None else revision & 0xFFFF
    for t in variants:
        if t.revision & 0xFFFF == special:
            return t
    if variants:
        return variants[0]
    known = ", ".join(f"{t.name} (0x{t.vendor_id:08X}/0x{t.product_code:08X})" for t in CATALOGUE)
    raise TerminalError(f"slave vendor/product: expected one of {known}, "
                        f"got 0x{vendor_id:08X}/0x{product_code:08X}")
