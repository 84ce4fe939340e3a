"""The emulated EL3356's measurement against Beckhoff's published figures and formulas
(el3356/1975487627 filter table, el3356/1975507083 weight calculation, el3356/1976578827
self-calibration, el3356/1942779275 measuring range)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from sim.ethercat.binding import load_cell_for
from sim.ethercat.coe import SdoAbort
from sim.ethercat.esc import SlaveController
from sim.ethercat.load_cell import CONVERSION_HZ
from sim.ethercat.sii import INPUT_SM_START
from sim.ethercat.terminals import EL3356, EL3356_0010
from sim.schema.ethercat import PRE_OP

DT = 1e-3  # the rig's cycle, s
IIR_SHIFT = (1, 2, 4, 6, 8, 10, 12, 14)  # Beckhoff's a0 = 2^-shift of IIR1..IIR8
N_PER_COUNT = 1 / 50.0  # defaults: nominal load 5, scale 1000, the emulated 2 mV/V at 100 N


def _cell(terminal=EL3356_0010, **settings: tuple[str, float]):
    slave = SlaveController(terminal, 1)
    slave.mem[0x0130] = PRE_OP  # AL status: settings are written from PRE-OP on
    for sub, (fmt, value) in settings.items():
        slave.od.download(0x8000, int(sub[1:], 16), struct.pack(fmt, value))
    return slave, load_cell_for(slave, DT)


def _run(slave, cell, forces, control: int = 0):
    """The INT32 value and the status word after each cycle of `forces` (N)."""
    outputs = struct.pack("<H", control)
    values, status = [], []
    for f in forces:
        cell.step(f, slave.mem, INPUT_SM_START, outputs)
        st, v = struct.unpack_from("<Hi", slave.mem, INPUT_SM_START)
        values.append(v)
        status.append(st)
    return np.array(values, float), np.array(status)


def _gain(setting: int, f_hz: float) -> float:
    """|H| of the terminal's filter `setting` at `f_hz`, from a sine through the chain."""
    slave, cell = _cell(s11=("<H", setting))
    tau = 0.0 if setting < 2 else 2.0 ** IIR_SHIFT[setting - 2] / CONVERSION_HZ  # an IIR's, s
    t = np.arange(round((8 / f_hz + 10 * tau) / DT)) * DT  # settled, then 4 periods
    force = 50.0 * np.sin(2 * math.pi * f_hz * t)
    values, _ = _run(slave, cell, force)
    tail = t > t[-1] - 4 / f_hz  # the last four periods
    basis = np.column_stack([np.sin(2 * math.pi * f_hz * t[tail]),
                             np.cos(2 * math.pi * f_hz * t[tail])])
    coef, *_ = np.linalg.lstsq(basis, values[tail] * N_PER_COUNT, rcond=None)
    return float(np.hypot(*coef)) / 50.0


@pytest.mark.parametrize(("setting", "f3db_hz", "tolerance"), [
    (0, 22.0, 0.03), (1, 25.0, 0.08),  # FIR 50 / 60 Hz: a 1/50 s, 1/60 s average: 0.443 / T
    # IIR3 .. IIR8 (settings 4-9; IIR1, IIR2 cut off above the 1 kHz cycle's Nyquist frequency)
    (4, 125.0, 0.25), (5, 30.0, 0.25), (6, 8.0, 0.25), (7, 2.0, 0.25), (8, 0.5, 0.25),
    pytest.param(9, 0.1, 0.25, marks=pytest.mark.slow)])
def test_the_filters_cut_off_where_beckhoffs_table_says(setting, f3db_hz, tolerance):
    # at the table's -3 dB frequency the emulated filter's gain is 1/sqrt(2), within the
    # tolerance of the frequency (a one-pole's or an average's slope there turns it into gain)
    lo, hi = _gain(setting, f3db_hz * (1 + tolerance)), _gain(setting, f3db_hz * (1 - tolerance))
    assert lo < 1 / math.sqrt(2) < hi
    if f3db_hz >= 8:  # and passes the band well below (the slow ones: too long a run here)
        assert _gain(setting, f3db_hz / 10) > 0.99


def test_the_fir_50_hz_is_a_notch_and_delays_the_force_by_half_its_length():
    assert _gain(0, 50.0) < 1e-3 and _gain(0, 100.0) < 1e-3
    slave, cell = _cell()  # filter on by default: FIR 50 Hz
    values, _ = _run(slave, cell, [0.0] * 5 + [10.0] * 40)
    step = values * N_PER_COUNT
    assert step[5 + 19] == pytest.approx(10.0) and step[5 + 18] < 10.0  # 20 ms to settle
    assert step[5 + 9] == pytest.approx(5.0)  # half way at 10 ms: a 10 ms group delay


def test_the_el3356_0000_updates_every_10_ms_and_the_0010_every_cycle():
    for terminal, period in ((EL3356, 10), (EL3356_0010, 1)):
        slave, cell = _cell(terminal, s01=("<B", 0))  # filter off
        values, status = _run(slave, cell, np.arange(1.0, 61.0))
        changes = np.flatnonzero(np.diff(values)) + 1
        assert np.all(np.diff(changes) == period)
        toggles = np.flatnonzero(np.diff(status >> 15 & 1)) + 1
        np.testing.assert_array_equal(toggles, changes)  # TxPDO Toggle flips with each update


def test_the_weight_calculation_is_beckhoffs():
    # Y_R = 1.5 mV/V (75 N on the 2 mV/V, 100 N cell); Y_L = (Y_R - Czb) / (Cn - Czb) * Emax;
    # Y_S = Y_L * As; Y_G = Y_S * g / 9.80665; Y = Y_G * gain - tare
    cn, czb, emax, a_s, g, gain, tare = 2.1, 0.1, 120.0, 100.0, 9.81, 1.5, 40.0
    slave, cell = _cell(s01=("<B", 0), s23=("<f", cn), s25=("<f", czb), s24=("<f", emax),
                        s27=("<f", a_s), s26=("<f", g), s21=("<f", gain), s22=("<f", tare))
    values, _ = _run(slave, cell, [75.0])
    y_r = 75.0 / 100.0 * 2.0
    expected = ((y_r - czb) / (cn - czb) * emax * a_s) * (g / 9.80665) * gain - tare
    assert values[-1] == pytest.approx(expected, abs=1.0)
    assert slave.od.value(0x6000, 0x11) == values[-1]  # the SDO reads the live value


def test_a_self_calibration_freezes_the_value_with_its_status_bits():
    slave, cell = _cell(s01=("<B", 0), s31=("<H", 10), s32=("<H", 2))  # every 1 s
    force = np.linspace(0.0, 30.0, 3000)
    values, status = _run(slave, cell, force)
    busy = (status >> 7 & 1).astype(bool)
    invalid = (status >> 3 & 1).astype(bool)
    np.testing.assert_array_equal(busy, invalid)
    starts = np.flatnonzero(np.diff(busy.astype(int)) == 1) + 1
    lengths = [np.argmin(busy[s:]) for s in starts]
    assert list(starts) == [999, 999 + 150 + 1000]  # due 1 s after the previous one
    assert lengths == [150, 220]  # every 2nd with its 70 ms self-test
    assert np.all(np.diff(values[starts[0] - 1:starts[0] + 150]) == 0)  # frozen meanwhile
    # "Disable calibration" in the control word: none; "Start calibration": one at once
    slave, cell = _cell(s01=("<B", 0), s31=("<H", 10))
    _, status = _run(slave, cell, force, control=0b10)
    assert not np.any(status >> 7 & 1)
    _, status = _run(slave, cell, force[:200], control=0b11)
    assert status[0] >> 7 & 1 and np.argmin(status >> 7 & 1) == 150


def test_overrange_past_the_bridge_input_range_sets_its_bits_and_holds_the_end_value():
    slave, cell = _cell(s01=("<B", 0))
    values, status = _run(slave, cell, [260.0, 300.0, -300.0])  # end: 27 mV at 5 V = 270 N
    assert [s >> 1 & 1 for s in status] == [0, 1, 1] and [s >> 6 & 1 for s in status] == [0, 1, 1]
    np.testing.assert_allclose(values * N_PER_COUNT, [260.0, 270.0, -270.0], atol=0.05)


def test_tara_and_input_freeze():
    slave, cell = _cell(s01=("<B", 0))
    values, _ = _run(slave, cell, [20.0, 20.0])
    assert values[-1] * N_PER_COUNT == pytest.approx(20.0)
    values, _ = _run(slave, cell, [20.0, 25.0], control=1 << 4)  # a rising edge of Tara
    assert list(values * N_PER_COUNT) == pytest.approx([0.0, 5.0], abs=0.05)
    values, _ = _run(slave, cell, [30.0, 40.0], control=1 << 2)  # Input freeze
    assert list(values * N_PER_COUNT) == pytest.approx([5.0, 5.0], abs=0.05)


def test_filters_the_emulator_does_not_have_are_refused():
    slave = SlaveController(EL3356, 1)
    slave.mem[0x0130] = PRE_OP
    with pytest.raises(SdoAbort) as info:  # 10: dynamic IIR, 11: PDO filter frequency
        slave.od.download(0x8000, 0x11, struct.pack("<H", 10))
    assert info.value.code == 0x06090031
