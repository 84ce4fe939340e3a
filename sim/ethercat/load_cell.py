"""The EL3356's measurement, one plant cycle at a time, as Beckhoff documents it.

force (N) -> the emulated load cell's bridge ratio Y_R (mV/V: force / capacity x rated output)
-> the terminal's filter (0x8000:01 on/off, 0x8000:11 which) -> its process-data update (every
10 ms on the EL3356-0000 whatever the filter, every cycle on the -0010) -> the weight calculation
(0x8000:21-27, `sim.ethercat.terminals.el3356_weight`) -> the INT32 value 0x6000:11 (and the REAL
0x6000:12) with the status word 0x6000:01-10, written into the slave's input image wherever the
assigned PDOs put them; the control word 0x7000:01-05 is read from its outputs as they act.

Beckhoff's pages (sources in docs/ethercat.md, "The EL3356's measurement"):
- filters (el3356/1975487627): "activated by default as 50Hz-FIR"; FIR 50 Hz and FIR 60 Hz are
  notch filters, modelled as moving averages over 1/50 s and 1/60 s: the -3 dB frequency of an
  average over T is 0.443 / T (22.2 Hz and 26.6 Hz; the table gives 22 Hz and 25 Hz, and gives
  "approx. 0.443 * PDO value" for the PDO filter frequency: the same law). IIR1-IIR8 are
  y += a0 (x - y) with a0 = 2^-1, 2^-2, 2^-4, ... 2^-14 at the conversion rate; the table's
  -3 dB frequencies (2000 Hz .. 0.1 Hz) put that rate near `CONVERSION_HZ` (derived in
  docs/ethercat.md). Settings 10 (dynamic IIR) and 11 (PDO filter frequency) are not emulated: a
  write of them is refused (SDO abort "value too high"), so no run uses a filter the emulator
  does not have;
- update: "Filter deactivated: min. 10 ms" and FIR/IIR "min. 10 ms" on the EL3356; the -0010 is
  cycle-synchronous (conversion 312.5 us with the FIR 50 Hz, min. 100 us without filter);
- self-calibration (el3356/1976578827): every 0x8000:31 x 100 ms (default 3 min), "duration approx.
  150 ms", with a self-test of 70 ms more every 0x8000:32-th time (default 10); the values are
  frozen meanwhile (el3356/5043372427) with "Calibration in progress" (0x6000:08) and "Data
  invalid" (0x6000:04: "invalid, e.g. during calibration") set; "Disable calibration" 0x7000:02
  in the control word suppresses it, a rising edge of "Start calibration" 0x7000:01 starts one;
- overrange (el3356/1942779275): the bridge input's typical measuring range is +-27 mV; past it
  "Overrange" 0x6000:02 and "Error" 0x6000:07 are set (as the EL3351 documents for its
  0x60x0:02 / :07) and the value stays at the end value. The emulated bridge supply is
  `BRIDGE_SUPPLY_V`;
- "Input freeze" 0x7000:03 holds the value; a rising edge of "Tara" 0x7000:05 sets the tare
  0x8000:22 so that the value reads 0 (el3356/1976646539); "TxPDO Toggle" 0x6000:10 toggles
  with every update of the value. "Steady state" 0x6000:09 is not emulated (always 0).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable

from sim.ethercat.coe import ObjectDictionary
from sim.schema.bus import Offsets

__all__ = [
    "BRIDGE_END_MV",
    "BRIDGE_SUPPLY_V",
    "CALIBRATION_S",
    "CONVERSION_HZ",
    "FILTER_SETTINGS",
    "SELF_TEST_S",
    "LoadCell",
]

BRIDGE_SUPPLY_V = 5.0
"""The emulated load cell's bridge supply (the terminal's reference input U_ref), V."""
BRIDGE_END_MV = 27.0
"""End of the bridge input's typical measuring range, mV (el3356/1942779275)."""
CONVERSION_HZ = 12_500.0
"""The rate the IIR filters run at, Hz (from Beckhoff's -3 dB table; docs/ethercat.md)."""
CALIBRATION_S, SELF_TEST_S = 0.150, 0.070
"""Duration of a self-calibration, and of the self-test added every n-th time, s."""
FILTER_SETTINGS = 9
"""The highest 0x8000:11 the emulator has: 0 FIR 50 Hz, 1 FIR 60 Hz, 2-9 IIR1-IIR8."""
_FIR_HZ = (50.0, 60.0)
_IIR_SHIFT = (1, 2, 4, 6, 8, 10, 12, 14)
_INT32 = (-(1 << 31), (1 << 31) - 1)
# status word bits (0x6000:nn is bit nn - 1) and control word bits (0x7000:nn likewise)
_OVERRANGE, _INVALID, _ERROR, _CALIBRATING, _TOGGLE = 1 << 1, 1 << 3, 1 << 6, 1 << 7, 1 << 15
_START_CAL, _DISABLE_CAL, _FREEZE, _TARA = 1 << 0, 1 << 1, 1 << 2, 1 << 4

Weight = Callable[[Callable[[int, int], int | float | str]], tuple[float, float]]
"""(counts per mV/V, counts at 0 mV/V) from the terminal's 0x8000 settings."""


class _Filter:
    """The filter 0x8000:01 / :11 selects, on the cycle grid (`dt` s): y(x) one cycle each."""

    def __init__(self, enabled: bool, setting: int, dt: float, start: float) -> None:
        self.kind = "none" if not enabled else "fir" if setting < 2 else "iir"
        self.y = start
        if self.kind == "fir":
            n = 1.0 / (_FIR_HZ[setting] * dt)  # samples in the average
            self.k, self.frac, self.n = int(n), n - int(n), n
            self.ring = [start] * (self.k + 1)  # x[t - k] .. x[t]
            self.head, self.total = 0, start * (self.k + 1)  # their sum
        elif self.kind == "iir":
            a0 = 2.0 ** -_IIR_SHIFT[setting - 2]
            self.a = 1.0 - (1.0 - a0) ** (CONVERSION_HZ * dt)  # the conversions of one cycle

    def __call__(self, x: float) -> float:
        if self.kind == "iir":
            self.y += self.a * (x - self.y)
        elif self.kind == "fir":
            if self.k == 0:
                return x
            ring, k = self.ring, self.k
            self.head = (self.head + 1) % (k + 1)
            self.total += x - ring[self.head]  # x[t - k - 1] leaves, x[t] enters
            ring[self.head] = x
            # the average over n = k + frac cycles: x[t - k] weighs frac
            self.y = (self.total - (1.0 - self.frac) * ring[(self.head + 1) % (k + 1)]) / self.n
        else:
            self.y = x
        return self.y


class LoadCell:
    """An EL3356's measurement chain on the cycle grid `dt` (s): `step(force)` once a cycle.

    `update_s`: its process-data update period (0: every cycle); `capacity_n`, `rated_mv_v`: the
    emulated load cell; `weight`: its weight calculation; `offsets`: () -> (inputs, outputs)
    where the assigned PDOs put each object (bit offset, bits), read again when they change.
    """

    def __init__(self, od: ObjectDictionary, dt: float, update_s: float, *, capacity_n: float,
                 rated_mv_v: float, weight: Weight,
                 offsets: Callable[[], tuple[Offsets, Offsets]]) -> None:
        self.od, self.dt = od, dt
        self.mv_v_per_n = rated_mv_v / capacity_n
        self._weight, self._offsets = weight, offsets
        self._every = max(1, round(update_s / dt)) if update_s > 0 else 1
        self._ratio = 0.0  # the filtered bridge ratio, mV/V
        self.value, self.status = 0, 0  # what the process data show now
        self._since_update = 0
        self._since_calibration = 0
        self._calibrations = 0
        self._calibrating = 0  # cycles of a calibration left
        self._control = 0  # the last control word (for edges)
        od.listeners.append(self._configure)
        self._configure(0x8000, 0x01)
        self._configure(0x1C12, 0)

    def _configure(self, index: int, sub: int) -> None:
        """Settings written: weight factors, filter and placement again as they concern."""
        value = self.od.value
        if index == 0x8000 or index in (0x1C12, 0x1C13):
            self.per_mv_v, self.at_zero = self._weight(value)
        if index == 0x8000 and sub in (0x01, 0x11):
            self.filter = _Filter(bool(value(0x8000, 0x01)), int(value(0x8000, 0x11)),
                                  self.dt, self._ratio)
        if index in (0x1C12, 0x1C13):
            inputs, outputs = self._offsets()
            self._at = {key: inputs.get((0x6000, sub)) for key, sub in
                        (("value", 0x11), ("real", 0x12))}
            over = inputs.get((0x6000, 0x02))  # the status word starts a bit before it
            self._at["status"] = None if over is None else (over[0] - 1, 16)
            self._control_at = outputs.get((0x7000, 0x01))

    def step(self, force_n: float, mem: bytearray, inputs_at: int, outputs: bytes) -> None:
        """One cycle with `force_n` (N) at the cell: the filter runs, and the value and status
        are updated as the terminal does (`mem`: the slave's memory, its inputs at byte
        `inputs_at`; `outputs`: its outputs as they act, for the control word)."""
        control = self._control_word(outputs)
        rising = control & ~self._control
        self._control = control
        ratio = force_n * self.mv_v_per_n if math.isfinite(force_n) else 0.0
        end = BRIDGE_END_MV / BRIDGE_SUPPLY_V
        over = abs(ratio) > end
        self._ratio = self.filter(max(-end, min(end, ratio)))
        self._calibration(control, rising)
        self._since_update += 1
        if self._since_update >= self._every:
            self._since_update = 0
            if rising & _TARA:
                self._tare()
            status = self.status & _TOGGLE
            if self._calibrating:
                status |= _INVALID | _CALIBRATING  # the last value stays
            else:
                if not control & _FREEZE:
                    c = round(self._ratio * self.per_mv_v + self.at_zero)
                    self.value = min(max(c, _INT32[0]), _INT32[1])
                status |= (_OVERRANGE | _ERROR) if over else 0
            self.status = status ^ _TOGGLE
        self._write(mem, inputs_at)

    def _control_word(self, outputs: bytes) -> int:
        at = self._control_at
        if at is None or at[0] % 8 or at[0] // 8 + 2 > len(outputs):
            return 0
        return outputs[at[0] // 8] | outputs[at[0] // 8 + 1] << 8

    def _calibration(self, control: int, rising: int) -> None:
        """The self-calibration's timer, started by a rising 0x7000:01 or every 0x8000:31 x 0.1 s
        unless 0x7000:02 is set."""
        if self._calibrating:
            self._calibrating -= 1
            return
        self._since_calibration += 1
        due = self._since_calibration * self.dt >= float(self.od.value(0x8000, 0x31)) * 0.1
        if rising & _START_CAL or (due and not control & _DISABLE_CAL):
            self._calibrations += 1
            with_test = self._calibrations % max(1, int(self.od.value(0x8000, 0x32))) == 0
            seconds = CALIBRATION_S + (SELF_TEST_S if with_test else 0.0)
            self._calibrating = max(1, round(seconds / self.dt))
            self._since_calibration = 0
        elif due:
            self._since_calibration = 0

    def _tare(self) -> None:
        """Tara: the tare 0x8000:22 set so that the value now reads 0."""
        entry = self.od.entry(0x8000, 0x22)
        entry.value = float(entry.value) + self._ratio * self.per_mv_v + self.at_zero
        for listener in self.od.listeners:
            listener(0x8000, 0x22)

    def _write(self, mem: bytearray, base: int) -> None:
        """The value and status into the input image where the assigned PDOs put them, and into
        the dictionary's input objects (their SDO upload reads the live values)."""
        at = self._at
        if at["status"] is not None:
            struct.pack_into("<H", mem, base + at["status"][0] // 8, self.status)
        if at["value"] is not None:
            struct.pack_into("<i", mem, base + at["value"][0] // 8, self.value)
        if at["real"] is not None:
            struct.pack_into("<f", mem, base + at["real"][0] // 8, float(self.value))
        entries = self.od.objects[0x6000].entries
        entries[0x11].value = self.value
        for sub in (0x02, 0x04, 0x07, 0x08, 0x10):
            entries[sub].value = self.status >> (sub - 1) & 1
