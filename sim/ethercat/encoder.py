"""The EL5101's "set counter", one plant cycle at a time, as Beckhoff documents it.

The counter keeps its count across runs (it is not reset when the bus starts, only by "set
counter" or a reference mark); a rising edge of the set-counter bit in the outputs loads the
set-counter value into the counter, and the terminal acknowledges with "set counter done" in its
status while the bit stays set:
- MDP 511 (the default, 0x1602 / 0x1A03): "7010:03 Set counter", "7010:11 Set counter value: The
  counter value to be set via "Set counter" (index 0x7010:03)" (el5101/4549347467); "6010:03 Set
  counter done: The counter was set" (el5101/1862397195);
- legacy (MDP 510, 0x1600 / 0x1A00): "CB.2 CNT_SET | rise | The counter is set with rising edge of
  CNT_SET to the value specified via the process data (index 0x7000:02)" (el5101/1716211595); its
  acknowledge is bit 2 of the status byte 0x6000:01 (LinuxCNC's EtherCAT driver
  `lcec_el5101.c`: CNTSET_ACC; Beckhoff's table of the status byte was not found).
That the done bit clears when the set bit does is not stated for the EL5101 (Beckhoff says so for
the EL515x); it is modelled so.
"""

from __future__ import annotations

from collections.abc import Callable

from sim.schema.bus import Offsets

__all__ = ["SetCounter"]

# (request bit, value entry, done bit) of each layout: (object, bit within the object's entry)
_MDP511 = ((0x7010, 0x03, 0), (0x7010, 0x11), (0x6010, 0x03, 0))
_LEGACY = ((0x7000, 0x01, 2), (0x7000, 0x02), (0x6000, 0x01, 2))


class SetCounter:
    """An EL5101's counter offset and its set-counter handshake: `count(raw, ...)` once a cycle
    turns the plant's count into the counter's, `span` the counter's range (2^16 or 2^32);
    `offsets`: () -> (inputs, outputs) where the assigned PDOs put each object."""

    def __init__(self, span: int, offsets: Callable[[], tuple[Offsets, Offsets]]) -> None:
        self.span = span
        self._offsets = offsets
        self.offset = 0  # counts added to the plant's
        self._requested = False
        self.place()

    def place(self, *_: int) -> None:
        """Where the handshake's objects are in the current PDO assignment (none: no handshake)."""
        inputs, outputs = self._offsets()
        self._at = None
        for request, value, done in (_MDP511, _LEGACY):
            r, v, d = outputs.get(request[:2]), outputs.get(value), inputs.get(done[:2])
            if r is not None and v is not None and d is not None:
                self._at = (r[0] + request[2], v, d[0] + done[2])
                return

    def count(self, raw: int, mem: bytearray, inputs_at: int, outputs: bytes) -> int:
        """The counter this cycle for the plant's `raw` count, after the outputs' set-counter
        request; "set counter done" written into the inputs in `mem` (from byte `inputs_at`)."""
        at = self._at
        if at is None:
            return (raw + self.offset) % self.span
        request_bit, (value_bit, value_bits), done_bit = at
        requested = bool(_bits(outputs, request_bit, 1))
        if requested and not self._requested:
            self.offset = (_bits(outputs, value_bit, value_bits) - raw) % self.span
        self._requested = requested
        byte, mask = inputs_at + done_bit // 8, 1 << done_bit % 8
        mem[byte] = mem[byte] | mask if requested else mem[byte] & ~mask & 0xFF
        return (raw + self.offset) % self.span


def _bits(image: bytes, bit: int, bits: int) -> int:
    """`bits` bits of `image` from bit `bit` (little-endian), 0 past its end."""
    end = (bit + bits + 7) // 8
    if end > len(image):
        return 0
    return int.from_bytes(image[bit // 8:end], "little") >> bit % 8 & (1 << bits) - 1
