"""sim.ethercat without a network: SII images read the way SOEM reads them, the AL state machine,
working-counter rules, FMMU process data, the watchdog, cable pulls, the plant binding, faults and
the rig bus schema."""

from __future__ import annotations

import struct

import pytest

from sim.ethercat.binding import LinearPlant, OffsetPlant, ProcessBinding
from sim.ethercat.esc import SlaveController
from sim.ethercat.faults import FaultError, FaultInjector, LoseFrames, PullCable, parse_fault
from sim.ethercat.frames import (
    APRD,
    APWR,
    BRD,
    BWR,
    FPRD,
    FPRW,
    FPWR,
    LRD,
    LRW,
    LWR,
    FrameError,
    build_frame,
    datagrams,
    read_datagrams,
)
from sim.ethercat.segment import Segment
from sim.ethercat.sii import INPUT_SM_START, OUTPUT_SM_START, crc8
from sim.ethercat.terminals import CATALOGUE, TerminalError, terminal_for
from sim.schema.bus import BusConfig, load_bus
from sim.schema.configfile import ConfigError, parse_model
from sim.schema.ethercat import INIT, OP, PRE_OP, SAFE_OP

REFERENCE = "configs/rig/reference.yaml"
BY_NAME = {t.name: t for t in CATALOGUE}
EL5101_LEGACY = ((BY_NAME["EL5101"].pdo(0x1600),), (BY_NAME["EL5101"].pdo(0x1A00),))
"""(outputs, inputs) of the EL5101's legacy "MDP 510" assignment, Beckhoff's (3.0) and (5.0)."""


# -- SII, read as SOEM's ecx_siifind / ecx_siistring / ecx_siiPDO / ecx_siiSM do ---------------
def _find(image: bytes, cat: int) -> int:
    """Byte address of category `cat`'s size word (SOEM's ecx_siifind), 0 if absent."""
    a = 0x80
    p = struct.unpack_from("<H", image, a)[0]
    a += 2
    while p not in (cat, 0xFFFF):
        size = struct.unpack_from("<H", image, a)[0]
        a += 2 + 2 * size
        p = struct.unpack_from("<H", image, a)[0]
        a += 2
    return a if p == cat else 0


def _pdo_bits(image: bytes, cat: int) -> dict[int, int]:
    """Bits per sync manager of a PDO category, traversed word by word as ecx_siiPDO does."""
    a = _find(image, cat)
    if not a:
        return {}
    length = struct.unpack_from("<H", image, a)[0]
    a += 2
    c, bits = 1, {}
    while c < length:
        n_entries, sm = image[a + 2], image[a + 3]
        a += 8
        c += 4
        for _ in range(n_entries):
            bits[sm] = bits.get(sm, 0) + image[a + 5]
            a += 8
            c += 4
    return bits


def _string1(image: bytes) -> str:
    a = _find(image, 10) + 2
    n = image[a + 1]
    return image[a + 2:a + 2 + n].decode()


def _crc8_by_division(data: bytes) -> int:
    """CRC-8 (x^8 + x^2 + x + 1, initial 0xFF) as the remainder of a polynomial division."""
    value = int.from_bytes(data, "big") ^ (0xFF << 8 * (len(data) - 1))
    value <<= 8
    poly = 0x107
    for shift in range(value.bit_length() - 9, -1, -1):
        if value >> (shift + 8) & 1:
            value ^= poly << shift
    return value


@pytest.mark.parametrize("terminal", CATALOGUE, ids=lambda t: t.name)
def test_sii_reads_back_as_soem_reads_it(terminal):
    image = terminal.sii(serial=7)
    vendor, product, revision, serial = struct.unpack_from("<IIII", image, 0x10)
    assert (vendor, product, revision, serial) == (terminal.vendor_id, terminal.product_code,
                                                   terminal.revision, 7)
    general = _find(image, 30) + 2
    # as real EL3xxx terminals' SII reads (jeffective/gatorcat info.md): mailboxes at 0x1000 /
    # 0x1080 (128 bytes), bootstrap 0x1000 / 0x10F4 (244 bytes), CoE, its details
    if terminal.mailbox:
        assert struct.unpack_from("<HHHHH", image, 0x30) == (0x1000, 128, 0x1080, 128, 0x0004)
        assert struct.unpack_from("<HHHH", image, 0x28) == (0x1000, 244, 0x10F4, 244)
        assert image[general + 5] == 0x07
    else:                 # the coupler: no mailbox, no CoE
        assert struct.unpack_from("<HHHHHHHHH", image, 0x28) == (0,) * 9
        assert image[general + 5] == 0
    assert _string1(image) == terminal.name
    assert _pdo_bits(image, 50) == ({3: 8 * terminal.input_bytes} if terminal.inputs else {})
    assert _pdo_bits(image, 51) == ({2: 8 * terminal.output_bytes} if terminal.outputs else {})
    sm = _find(image, 41)
    if terminal.mailbox:
        assert struct.unpack_from("<HHBBBBHHBBBB", image, sm + 2) == (
            0x1000, 128, 0x26, 0, 1, 1, 0x1080, 128, 0x22, 0, 1, 2)
    if terminal.inputs or terminal.outputs:
        assert struct.unpack_from("<HHBBBB", image, sm + 2 + 16) == (
            OUTPUT_SM_START, terminal.output_bytes, 0x64, 0, int(terminal.output_bytes > 0), 3)
        assert struct.unpack_from("<HHBBBB", image, sm + 2 + 24) == (
            INPUT_SM_START, terminal.input_bytes, 0x20, 0, int(terminal.input_bytes > 0), 4)
    else:
        assert sm == 0
    assert image[14] == _crc8_by_division(image[:14])


@pytest.mark.parametrize("data", [b"", b"\x00", b"123456789", bytes(range(14))])
def test_crc8_agrees_with_polynomial_division(data):
    if data:
        assert crc8(data) == _crc8_by_division(data)
    else:
        assert crc8(data) == 0xFF


def test_terminal_sizes_match_the_datasheet_layouts():
    sizes = {t.name: (t.input_bytes, t.output_bytes) for t in CATALOGUE}
    # defaults: EL3356 0x1A00 + 0x1A01 / 0x1600; EL5101 "Standard 16 Bit (MDP 511)" 0x1A03 /
    # 0x1602 (6 and 4 bytes, Beckhoff's "(6.0)", "(4.0)"); EL41x2 two INT16
    assert sizes == {"EK1100": (0, 0), "EL3356": (6, 2), "EL3356-0010": (6, 2), "EL3102": (8, 0),
                     "EL5101": (6, 4),
                     "EL4132": (0, 4), "EL4102": (0, 4)}
    legacy = EL5101_LEGACY
    assert (sum(p.bits for p in legacy[1]) // 8, sum(p.bits for p in legacy[0]) // 8) == (5, 3)
    with pytest.raises(TerminalError, match="expected one of EK1100"):
        terminal_for(2, 0x12345678)


# -- a SOEM-like master in a few datagrams ---------------------------------------------------
def _segment(*names: str) -> Segment:
    return Segment([SlaveController(BY_NAME[n], i) for i, n in enumerate(names)])


def _send(seg: Segment, *items: tuple[int, int, bytes], now: float = 0.0):
    frame = build_frame([(cmd, i, addr, data) for i, (cmd, addr, data) in enumerate(items)])
    seg.process(frame, len(frame), now)
    return read_datagrams(frame)


def _fp(station: int, ado: int) -> int:
    return station | ado << 16


def _configure(seg: Segment) -> int:
    """Station addresses 0x1001.., SMs and FMMUs as SOEM's config_map programs them (outputs of
    all slaves first, then inputs); return the logical image size."""
    log = 0
    for i in range(len(seg.slaves)):
        _send(seg, (APWR, ((-i) & 0xFFFF) | 0x0010 << 16, struct.pack("<H", 0x1001 + i)))
    fmmus: dict[int, list[bytes]] = {i: [] for i in range(len(seg.slaves))}
    for attr, phys, kind in (("output_bytes", OUTPUT_SM_START, 2),
                             ("input_bytes", INPUT_SM_START, 1)):
        for i, s in enumerate(seg.slaves):
            n = getattr(s, attr)
            if n:
                fmmus[i].append(struct.pack("<IHBBHBBBxxx", log, n, 0, 7, phys, 0, kind, 1))
                log += n
    for i, t in enumerate(seg.slaves):
        sm = struct.pack("<HHBBBB", OUTPUT_SM_START, t.output_bytes, 0x64, 0,
                         int(t.output_bytes > 0), 0)
        sm += struct.pack("<HHBBBB", INPUT_SM_START, t.input_bytes, 0x20, 0,
                          int(t.input_bytes > 0), 0)
        _send(seg, (FPWR, _fp(0x1001 + i, 0x0810), sm))
        if fmmus[i]:
            _send(seg, (FPWR, _fp(0x1001 + i, 0x0600), b"".join(fmmus[i])))
    return log


def _request(seg: Segment, state: int, now: float = 0.0) -> int:
    return _send(seg, (BWR, 0x0120 << 16, struct.pack("<H", state)), now=now)[0][3]


def test_auto_increment_fixed_and_broadcast_addressing_count_as_ets_do():
    seg = _segment("EK1100", "EL3356", "EL5101", "EL4132")
    (_, address, data, wkc), = _send(seg, (APRD, 0xFFFE, bytes(2)))
    # ADP 0xFFFE: the third slave answers; every slave incremented ADP on the way
    assert (wkc, address & 0xFFFF, data) == (1, (0xFFFE + 4) & 0xFFFF, bytes([0x11, 0x01]))
    assert _send(seg, (BRD, 0x0130 << 16, bytes(2)))[0][3] == 4
    _configure(seg)
    assert [s.station for s in seg.slaves] == [0x1001, 0x1002, 0x1003, 0x1004]
    (_, _, data, wkc), = _send(seg, (FPRD, _fp(0x1003, 0x0010), bytes(2)))
    assert (wkc, data) == (1, struct.pack("<H", 0x1003))
    (_, _, data, wkc), = _send(seg, (FPRW, _fp(0x1002, 0x0200), struct.pack("<H", 0x00AA)))
    assert (wkc, data) == (3, bytes(2))  # old value back, new one stored
    assert _send(seg, (FPRD, _fp(0x1009, 0x0010), bytes(2)))[0][3] == 0
    assert _send(seg, (FPRD, _fp(0x1001, 0x1FFF), bytes(4)))[0][3] == 0  # beyond the ESC's memory


def test_brd_ors_the_slaves_data():
    seg = _segment("EK1100", "EL4132")
    _configure(seg)
    _request(seg, PRE_OP)
    _send(seg, (FPWR, _fp(0x1002, 0x0120), struct.pack("<H", OP)))  # invalid: error flag
    (_, _, data, wkc), = _send(seg, (BRD, 0x0130 << 16, bytes(2)))
    assert (wkc, data[0]) == (2, PRE_OP | 0x10)


@pytest.mark.parametrize("steps, expected", [
    ([PRE_OP], (PRE_OP, 0)),
    ([OP], (INIT | 0x10, 0x0011)),
    ([SAFE_OP], (INIT | 0x10, 0x0011)),
    ([PRE_OP, SAFE_OP, OP], (OP, 0)),
    ([PRE_OP, SAFE_OP, OP, INIT], (INIT, 0)),
    ([PRE_OP, OP], (PRE_OP | 0x10, 0x0011)),
    ([PRE_OP, OP, SAFE_OP], (PRE_OP | 0x10, 0x0011)),        # error: no way up without ack
    ([PRE_OP, OP, SAFE_OP | 0x10], (SAFE_OP, 0)),            # acknowledged
    ([PRE_OP, OP, INIT], (INIT | 0x10, 0x0011)),             # down is allowed, error kept
    ([PRE_OP, 3], (PRE_OP | 0x10, 0x0011)),                  # BOOT
])
def test_al_state_machine(steps, expected):
    seg = _segment("EL4132")
    _configure(seg)
    for state in steps:
        _request(seg, state)
    s = seg.slaves[0]
    assert (s.al_status, s.al_code) == expected


@pytest.mark.parametrize("name, wrong, code", [("EL4132", 0x0810, 0x001D),
                                                ("EL3102", 0x0818, 0x001E)])
def test_safe_op_refused_when_the_sync_managers_do_not_match_the_pdos(name, wrong, code):
    seg = _segment(name)
    _configure(seg)
    _send(seg, (FPWR, _fp(0x1001, wrong + 2), struct.pack("<H", 1)))  # SM length 1 byte
    _request(seg, PRE_OP)
    _request(seg, SAFE_OP)
    assert (seg.slaves[0].al_status, seg.slaves[0].al_code) == (PRE_OP | 0x10, code)


def test_eeprom_interface_reads_eight_bytes_at_a_word_address():
    seg = _segment("EL3356")
    _configure(seg)
    (_, _, status, _), = _send(seg, (FPRD, _fp(0x1001, 0x0502), bytes(2)))
    assert struct.unpack("<H", status)[0] & 0x0040  # 8-byte reads, not busy
    _send(seg, (FPWR, _fp(0x1001, 0x0502), struct.pack("<HHH", 0x0100, 0x0008, 0)))
    (_, _, data, wkc), = _send(seg, (FPRD, _fp(0x1001, 0x0508), bytes(8)))
    assert (wkc, struct.unpack("<II", data)) == (1, (0x2, 0x0D1C3052))
    _send(seg, (FPWR, _fp(0x1001, 0x0502), struct.pack("<HHH", 0x0200, 0x0008, 0)))  # write
    (_, _, status, _), = _send(seg, (FPRD, _fp(0x1001, 0x0502), bytes(2)))
    assert struct.unpack("<H", status)[0] & 0x2000  # command error: no EEPROM writes


def test_logical_process_data_and_working_counter_per_state():
    seg = _segment("EK1100", "EL3356", "EL5101", "EL4132")
    size = _configure(seg)
    assert size == 2 + 4 + 4 + 6 + 6  # outputs EL3356, EL5101, EL4132; inputs EL3356, EL5101
    _request(seg, PRE_OP)
    assert _send(seg, (LRW, 0, bytes(size)))[0][3] == 0  # PRE_OP: no process data
    _request(seg, SAFE_OP)
    seg.slaves[1].mem[INPUT_SM_START:INPUT_SM_START + 6] = bytes([1, 2, 3, 4, 5, 6])
    out = bytes(range(0x40, 0x40 + 10)) + bytes(12)
    (_, _, data, wkc), = _send(seg, (LRW, 0, out))
    assert wkc == 2  # SAFE_OP: inputs read (+1 each), outputs not written
    assert data[10:16] == bytes([1, 2, 3, 4, 5, 6])
    assert seg.slaves[3].output_image() == bytes(4)
    _request(seg, OP)
    (_, _, data, wkc), = _send(seg, (LRW, 0, out))
    assert wkc == 3 + 3 + 2  # pysoem's expected_wkc: 3 outputs x 2 + 2 inputs
    assert seg.slaves[3].output_image() == out[6:10]
    assert _send(seg, (LRD, 0, bytes(size)))[0][3] == 2
    assert _send(seg, (LWR, 0, out))[0][3] == 3
    assert _send(seg, (LRW, 10, bytes(6)))[0][3] == 1  # only the EL3356 inputs addressed


def test_watchdog_puts_outputs_safe_and_falls_to_safe_op_with_0x001b():
    seg = _segment("EK1100", "EL4132")
    size = _configure(seg)
    for state in (PRE_OP, SAFE_OP, OP):
        _request(seg, state, now=10.0)
    dac = seg.slaves[1]
    _send(seg, (LRW, 0, struct.pack("<hh", 12000, 0)), now=10.0)
    assert dac.watchdog_s == pytest.approx(0.1, rel=1e-12)  # 1000 x (2498 + 2) x 40 ns
    assert seg.next_deadline() == pytest.approx(10.1)
    assert seg.check_watchdogs(10.0999) == []
    assert dac.output_image()[:2] == struct.pack("<h", 12000)
    assert seg.check_watchdogs(10.1001) == [dac]
    assert (dac.al_status, dac.al_code) == (SAFE_OP | 0x10, 0x001B)
    assert dac.output_image() == bytes(4)
    assert size == 4
    # 50 ms when the master writes 500 ticks, as pysoem's set_watchdog does
    _send(seg, (FPWR, _fp(0x1002, 0x0420), struct.pack("<H", 500)))
    assert dac.watchdog_s == pytest.approx(0.05, rel=1e-12)


@pytest.mark.parametrize("disabled", [False, True])
def test_a_dac_whose_watchdog_is_disabled_holds_its_last_output(disabled):
    # EL41x2 0x4061:01 "disable watchdog timer to set output": with it the output stays at the
    # last value when the frames stop (the exciter stays driven), until the master is back
    seg = _segment("EK1100", "EL4132")
    _configure(seg)
    dac = seg.slaves[1]
    _request(seg, PRE_OP, now=10.0)
    dac.od.download(0x4061, 0x01, bytes([disabled]))
    for state in (SAFE_OP, OP):
        _request(seg, state, now=10.0)
    _send(seg, (LRW, 0, struct.pack("<hh", 12000, -700)), now=10.0)
    assert seg.check_watchdogs(10.2) == [dac]
    held = struct.pack("<hh", 12000, 0) if disabled else bytes(4)  # channel 2's is still on
    assert dac.output_image() == held
    _request(seg, INIT, now=11.0)  # the master back: the safe state again
    assert dac.output_image() == bytes(4)


def test_the_dl_status_reads_as_a_real_ek1100_segment():
    """As a real EK1100 and its terminals read (jeffective/gatorcat info.md, a dump of a real
    segment): the coupler's terminals on its port 1, no PDI watchdog on the coupler; every
    terminal's watchdog reloaded; the last one's port 1 closed."""
    seg = _segment("EK1100", "EL3356", "EL5101", "EL4132")
    dl = [struct.unpack_from("<H", s.mem, 0x0110)[0] for s in seg.slaves]
    assert dl == [0x5A31, 0x5A33, 0x5A33, 0x5613]


def test_cable_pull_leaves_the_slaves_beyond_unreachable():
    seg = _segment("EK1100", "EL3356", "EL5101", "EL4132")
    seg.pull_cable(2)
    assert _send(seg, (BRD, 0x0000, bytes(2)))[0][3] == 2
    dl = [struct.unpack_from("<H", s.mem, 0x0110)[0] for s in seg.slaves]
    assert dl[0] & 0x0C00 == 0x0800 and dl[1] & 0x0C00 == 0x0400  # port 1 closed at slave 2
    with pytest.raises(ValueError, match=r"first_lost: expected a position in 0\.\.3, got 4"):
        seg.pull_cable(4)


def test_malformed_frames_are_refused():
    frame = build_frame([(BRD, 0, 0, bytes(2))])
    with pytest.raises(FrameError, match="ethertype"):
        list(datagrams(frame[:12] + b"\x08\x00" + frame[14:], len(frame)))
    frame[14 + 2 + 6] = 0xFF  # data length beyond the frame
    with pytest.raises(FrameError, match="runs past the frame"):
        list(datagrams(frame, len(frame)))
    with pytest.raises(FrameError, match="frame length"):
        list(datagrams(frame, 20))


# -- binding -------------------------------------------------------------------------------------
@pytest.mark.parametrize("legacy", [False, True])
def test_the_encoder_is_loaded_by_set_counter_and_acknowledges_it(legacy):
    # EL5101: a rising "set counter" (0x7010:03; legacy CB.2 of 0x7000:01) loads the set-counter
    # value (0x7010:11; 0x7000:02); "set counter done" (0x6010:03; status bit 2) while it is held
    config = load_bus(REFERENCE)
    seg = _segment("EK1100", "EL3356-0010", "EL5101", "EL4132")
    encoder = seg.slaves[2]
    if legacy:
        _request(seg, PRE_OP)
        for index, pdo in ((0x1C12, 0x1600), (0x1C13, 0x1A00)):
            encoder.od.download(index, 0, b"\x00")
            encoder.od.download(index, 1, struct.pack("<H", pdo))
            encoder.od.download(index, 0, b"\x01")
        config = parse_model(_bus(**{'object: "0x6010:11"    # Counter value':
                                     'object: "0x6000:02"'}), BusConfig)
    _configure(seg)
    for state in (PRE_OP, SAFE_OP, OP):
        _request(seg, state)
    binding = ProcessBinding(config, seg.slaves, OffsetPlant(LinearPlant(), 40_000 * 5e-5))
    at, ctrl = (1, "<BH") if legacy else (2, "<HH")  # the counter's byte; the control's layout

    def cycle(set_counter: bool, value: int, drive_count: int = 0) -> tuple[int, int]:
        control = struct.pack(ctrl, set_counter << 2, value)
        _send(seg, (LWR, 0, bytes(2) + control + struct.pack("<hh", drive_count, 0)))
        binding.step()
        image = encoder.mem[INPUT_SM_START:INPUT_SM_START + encoder.input_bytes]
        return image[0] >> 2 & 1, struct.unpack_from("<H", image, at)[0]

    assert cycle(False, 0) == (0, 40_000)  # kept from earlier runs
    assert cycle(True, 123) == (1, 123)    # set, acknowledged
    assert cycle(True, 500) == (1, 123)    # no new edge: not set again
    assert cycle(False, 0) == (0, 123)     # request dropped: done cleared
    assert cycle(False, 0, 3277) == (0, 123 + 40)  # 1 V: 2 N, 2 mm, 40 counts on from there


def test_binding_inverts_the_calibration_and_steps_once_per_call():
    config = load_bus(REFERENCE)
    seg = _segment("EK1100", "EL3356-0010", "EL5101", "EL4132")
    _configure(seg)
    for state in (PRE_OP, SAFE_OP, OP):
        _request(seg, state)
    binding = ProcessBinding(config, seg.slaves, LinearPlant(gain_n_per_v=2.0,
                                                             compliance_m_per_n=1e-3))
    drive_count = 9830  # 2.99998 V
    _send(seg, (LWR, 0, bytes(6) + struct.pack("<hh", drive_count, 0)))
    cell = seg.slaves[1].od
    cell.download(0x8000, 0x01, b"\x00")  # its filter off: the value is each cycle's force
    binding.step()
    assert binding.drive_v == pytest.approx(drive_count * 10 / 32767, rel=1e-12)
    # the EL3356's value is what the terminal computes from its 0x8000 settings (defaults here:
    # 50 counts a newton for the emulated 2 mV/V, 100 N cell), not the bus file's 1 mN a count
    _, value = struct.unpack_from("<Hi", seg.slaves[1].mem, INPUT_SM_START)
    assert value == round(2.0 * binding.drive_v * 50.0)
    for sub, rated in ((0x23, 2.0), (0x24, 100.0), (0x27, 1000.0)):  # as reference.yaml writes
        cell.download(0x8000, sub, struct.pack("<f", rated))
    binding.step()
    _, value = struct.unpack_from("<Hi", seg.slaves[1].mem, INPUT_SM_START)
    assert value == round(2.0 * binding.drive_v / 1e-3)
    counter = struct.unpack_from("<H", seg.slaves[2].mem, INPUT_SM_START + 2)[0]
    assert counter == round(2e-3 * binding.drive_v / 5e-5)
    assert binding.steps == 2
    _request(seg, SAFE_OP)
    assert binding.current_drive_v() == 0.0  # the DAC's safe state once it left OP


def test_binding_of_a_line_without_the_configured_encoder_leaves_it_unbound():
    seg = _segment("EK1100", "EL3356-0010", "EL4132")
    binding = ProcessBinding(load_bus(REFERENCE), seg.slaves, LinearPlant())
    assert binding.unbound == ["displacement"]
    binding.step()
    assert binding.steps == 1


def test_the_dacs_safe_state_is_its_manufacturer_default_unless_a_user_default_is_set():
    # Beckhoff EL41x2: on watchdog expiry and outside OP the output is the manufacturer's default,
    # 0 V (count 0), or the user default (0x4063) where 0x4061:02 enables it: never what the bus
    # file's calibration calls 0 V drive. With alt.yaml's amplifier biased at 5 V that is -5 V.
    config = load_bus("configs/rig/alt.yaml")
    seg = _segment("EK1100", "EL3102", "EL5101", "EL4102")
    binding = ProcessBinding(config, seg.slaves, LinearPlant())
    dac = seg.slaves[3]
    assert dac.safe_outputs == bytes(4)
    assert binding.current_drive_v() == pytest.approx(-5.0, abs=1e-3)
    _request(seg, PRE_OP)
    dac.od.download(0x4063, 0, struct.pack("<h", 16384))   # user default: 5 V at the terminal
    dac.od.download(0x4061, 0x02, b"\x01")                  # enabled
    assert dac.safe_outputs == struct.pack("<hh", 16384, 0)
    assert binding.current_drive_v() == pytest.approx(0.0, abs=10 / 32767)


@pytest.mark.parametrize("key, value, count", [
    ("drive", 12.0, 32767), ("drive", -12.0, -32767), ("drive", float("nan"), 0),
    ("drive", 1.0, 3277), ("force", 1e9, 2**31 - 1),
    ("displacement", 3.5, 70000 - 65536), ("displacement", -5e-5, 65535),
])
def test_signal_counts_saturate_or_wrap(key, value, count):
    spec = getattr(load_bus(REFERENCE).signals, key)
    assert spec.count(value) == count


# -- faults --------------------------------------------------------------------------------------
def test_fault_specs_parse():
    assert parse_fault("lose:probability=0.01") == LoseFrames(probability=0.01)
    assert parse_fault("lose:at=5,count=3") == LoseFrames(at=5, count=3)
    assert parse_fault("pull:slave=3,at=0x10") == PullCable(slave=3, at=16)
    assert parse_fault("safeop:slave=4,at=9,code=0x1A").code == 0x1A
    assert parse_fault("late:delay_us=1500,at=2").delay_us == 1500.0
    assert parse_fault("mute:ms=40").ms == 40.0


@pytest.mark.parametrize("text, match", [
    ("explode:at=3", "kind"),
    ("lose:probability=2", "probability"),
    ("lose:at", "expected key=value"),
    ("pull:at=3", "slave"),
    ("late:delay_us=abc", "delay_us: expected a number"),
    ("safeop:slave=1,colour=3", "colour"),
    ("mute:ms=0", "ms: Input should be greater than 0"),
    ("mute", "ms: Field required"),
])
def test_bad_fault_specs_are_refused(text, match):
    with pytest.raises(FaultError, match=match):
        parse_fault(text)


def test_injector_applies_each_fault_once_at_its_frame():
    seg = _segment("EK1100", "EL3356", "EL5101", "EL4132")
    inj = FaultInjector([parse_fault("safeop:slave=2,at=3"), parse_fault("pull:slave=4,at=5"),
                         parse_fault("lose:at=4,count=2")], seg)
    for k in range(3):
        inj.before(k)
    assert seg.slaves[1].al_code == 0 and seg.reachable == 4
    inj.before(3)
    inj.before(3)
    assert seg.slaves[1].al_code == 0x001A and len(inj.applied) == 1
    inj.before(7)  # a frame index jumped over: the pull at 5 still happens
    assert seg.reachable == 3
    assert [inj.lose(k) for k in range(3, 7)] == [False, True, True, False]
    with pytest.raises(FaultError, match=r"slave: expected a position in 1\.\.4, got 9"):
        FaultInjector([parse_fault("pull:slave=9")], seg)


def test_mute_drops_every_reply_for_its_time_from_the_first_frame():
    inj = FaultInjector([parse_fault("mute:ms=40")], _segment("EK1100"))
    assert [inj.mute(t) for t in (100.0, 100.0399, 100.0401, 100.5)] == [True, True, False, False]
    assert not FaultInjector([], _segment("EK1100")).mute(0.0)


def test_coe_faults_preset_a_setting_or_keep_it_against_writes():
    seg = _segment("EK1100", "EL4132")
    dac = seg.slaves[1]
    FaultInjector([parse_fault("preset:slave=2,index=0x4061,sub=1,value=1"),
                   parse_fault("stuck:slave=2,index=0x4063,sub=0")], seg)
    assert dac.od.value(0x4061, 0x01) == 1
    _request(seg, PRE_OP)
    dac.od.download(0x4063, 0, struct.pack("<h", 16384))  # acknowledged, not kept
    assert dac.od.value(0x4063, 0) == 0
    with pytest.raises(FaultError, match=r"slave 2 has no object 0x8000:24"):
        FaultInjector([parse_fault("stuck:slave=2,index=0x8000,sub=0x24")], seg)


def test_random_losses_follow_the_probability():
    inj = FaultInjector([parse_fault("lose:probability=0.1")], _segment("EK1100"), seed=3)
    lost = sum(inj.lose(k) for k in range(20000))
    assert abs(lost - 2000) < 5 * (20000 * 0.1 * 0.9) ** 0.5


# -- the bus file schema -----------------------------------------------------------------------
def _bus(**changes: str) -> str:
    text = open(REFERENCE, encoding="utf-8").read()
    for old, new in changes.items():
        assert old in text
        text = text.replace(old, new)
    return text


@pytest.mark.parametrize("old, new, match", [
    ("receive_timeout_us: 700", "receive_timeout_us: 1000001", r":6: receive_timeout_us: Input "
                                                                r"should be less than or equal"),
    ("slave: EL5101", "slave: EL9999", r"signals.displacement.slave: expected the name of exactly "
                                       r"one slave"),
    ("slave: EL4132", "slave: 7", r"signals.drive.slave: expected a slave position in 1..4"),
    ("scale: 1.0e-3", "scale: 0", r"signals.force.scale: expected a non-zero scale"),
    ("range: [-32767, 32767]", "range: [-40000, 32767]", r"signals.drive.range: expected lo < hi"),
    ("type: s32", "type: f32", r"signals.force.type"),
    ("watchdog_ms: 100 ", "watchdogs_ms: 100 ", r"watchdogs_ms: unknown key"),
    ("  - {name: EL4132, vendor_id: 0x00000002, product_code: 0x10243052, revision: 0x03FD0000}",
     "  - {name: EL4132, vendor_id: 0x00000002, product_code: 0x10243052, revision: 0x03FD0000,\n"
     "     startup: [{object: \"0x4061:01\", type: u8, value: 1}]}",
     r"rig.yaml:\d+: slaves\[3\]\.startup: 0x4061:01 = 1 disables the DAC's watchdog"),
])
def test_bad_bus_files_are_refused_with_file_and_line(old, new, match):
    with pytest.raises(ConfigError, match=match):
        parse_model(_bus(**{old: new}), BusConfig, source="rig.yaml")


def test_both_bus_files_load_and_name_their_drive_range():
    ref, alt = load_bus(REFERENCE), load_bus("configs/rig/alt.yaml")
    assert [s.name for s in ref.slaves] == ["EK1100", "EL3356-0010", "EL5101", "EL4132"]
    assert [s.name for s in alt.slaves] == ["EK1100", "EL3102", "EL5101", "EL4102"]
    assert ref.drive_limit_v() == pytest.approx(10.0, rel=1e-9)
    assert alt.drive_limit_v() == pytest.approx(5.0, rel=1e-9)
    assert alt.signals.drive.value(alt.signals.drive.count(0.0)) == pytest.approx(0, abs=2e-4)
