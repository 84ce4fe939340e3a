"""The emulated terminals: Beckhoff EK1100, EL3356, EL3102, EL5101, EL4132, EL4102.

Each terminal is its identity and process-data layout (the PDOs in its SII, hence the images SOEM
maps); what the entries mean for the rig (force, displacement, drive) is the rig bus file's signal
map, not the terminal. The layouts follow the terminals' default PDO assignment, with the bit-wise
status entries of the real terminals gathered into whole status bytes/words (reported as 0: OK).
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.ethercat.sii import Pdo, PdoEntry, build_sii

__all__ = ["BECKHOFF", "CATALOGUE", "Terminal", "TerminalError", "terminal_for"]

BECKHOFF = 0x00000002
"""Beckhoff's EtherCAT vendor id."""

# CoE data types (ETG.1020) as SOEM names them (ECT_UNSIGNED8 ...)
_U8, _U16, _S16, _S32 = 0x0005, 0x0006, 0x0003, 0x0004


class TerminalError(ValueError):
    """No emulation of the requested slave."""


@dataclass(frozen=True)
class Terminal:
    """An emulated slave's identity and its input (TxPDO) and output (RxPDO) layouts."""

    name: str
    product_code: int
    revision: int
    description: str
    inputs: tuple[Pdo, ...] = ()
    outputs: tuple[Pdo, ...] = ()
    vendor_id: int = BECKHOFF

    @property
    def input_bytes(self) -> int:
        """Size of the input image (SM3), bytes."""
        return (sum(p.bits for p in self.inputs) + 7) // 8

    @property
    def output_bytes(self) -> int:
        """Size of the output image (SM2), bytes."""
        return (sum(p.bits for p in self.outputs) + 7) // 8

    def sii(self, serial: int) -> bytes:
        """The SII EEPROM image of this terminal with serial number `serial`."""
        return build_sii(vendor_id=self.vendor_id, product_code=self.product_code,
                         revision=self.revision, serial=serial, name=self.name,
                         inputs=self.inputs, outputs=self.outputs)


def _e(index: int, sub: int, name: str, dtype: int, bits: int) -> PdoEntry:
    return PdoEntry(index, sub, name, dtype, bits)


_PAD8 = PdoEntry(0, 0, "", 0, 8)

_ANALOG_OUT_2CH = (
    Pdo(0x1600, "AO RxPDO-Map Outputs Ch.1", (_e(0x7000, 0x01, "Analog output", _S16, 16),)),
    Pdo(0x1601, "AO RxPDO-Map Outputs Ch.2", (_e(0x7010, 0x01, "Analog output", _S16, 16),)),
)

CATALOGUE: tuple[Terminal, ...] = (
    Terminal("EK1100", 0x044C2C52, 0x00120000, "EtherCAT coupler"),
    Terminal("EL3356", 0x0D1C3052, 0x00120000, "1-channel strain gauge (load cell) input",
             inputs=(Pdo(0x1A00, "RMB Status", (_e(0x6000, 0x01, "Status", _U16, 16),)),
                     Pdo(0x1A02, "RMB Value (INT32)", (_e(0x6000, 0x11, "Value", _S32, 32),))),
             outputs=(Pdo(0x1600, "RMB Control", (_e(0x7000, 0x01, "Control", _U16, 16),)),)),
    Terminal("EL3102", 0x0C1E3052, 0x00140000, "2-channel analog input +-10 V, 16 bit",
             inputs=tuple(Pdo(0x1A00 + 2 * ch, f"AI Standard Channel {ch + 1}",
                              (_e(0x6000 + 0x10 * ch, 0x01, "Status", _U8, 8), _PAD8,
                               _e(0x6000 + 0x10 * ch, 0x11, "Value", _S16, 16)))
                          for ch in range(2))),
    Terminal("EL5101", 0x13ED3052, 0x03FC0000, "incremental encoder interface, 16-bit counter",
             inputs=(Pdo(0x1A00, "ENC Status compact",
                         (_e(0x6000, 0x01, "Status", _U8, 8),
                          _e(0x6000, 0x11, "Counter value", _U16, 16),
                          _e(0x6000, 0x12, "Latch value", _U16, 16))),),
             outputs=(Pdo(0x1600, "ENC Control compact",
                          (_e(0x7000, 0x01, "Control", _U8, 8),
                           _e(0x7000, 0x11, "Set counter value", _U16, 16))),)),
    Terminal("EL4132", 0x10243052, 0x00130000, "2-channel analog output +-10 V, 16 bit",
             outputs=_ANALOG_OUT_2CH),
    Terminal("EL4102", 0x10063052, 0x00130000, "2-channel analog output 0-10 V, 16 bit",
             outputs=_ANALOG_OUT_2CH),
)


def terminal_for(vendor_id: int, product_code: int) -> Terminal:
    """The emulated terminal with this identity; `TerminalError` lists the known ones."""
    for t in CATALOGUE:
        if (t.vendor_id, t.product_code) == (vendor_id, product_code):
            return t
    known = ", ".join(f"{t.name} (0x{t.vendor_id:08X}/0x{t.product_code:08X})" for t in CATALOGUE)
    raise TerminalError(f"slave vendor/product: expected one of {known}, "
                        f"got 0x{vendor_id:08X}/0x{product_code:08X}")
