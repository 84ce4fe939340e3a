"""The master's CoE checks at bring-up against terminals that disagree with it, on the emulated
segment (root, veth; fixtures in tests/rig/conftest.py): settings stored in a terminal by an
earlier tool (`preset` faults), a setting the terminal does not take (`stuck`), and the EL3356's
self-calibration, which only the bus file's fixed outputs keep out of a run.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.backends.base import BackendError
from rig.backends.ethercat import EthercatBackend
from sim.schema.bus import load_bus

pytestmark = pytest.mark.xdist_group("bus")  # one worker runs every bus test

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "configs/rig/reference.yaml"
NO_FIXED_OUTPUTS = {  # reference.yaml without its "disable calibration" output
    '    outputs:               # held in the process data from bring-up on (PDO 0x1600 RMB '
    'Control)\n      - {object: "0x7000:02", type: u8, value: 1}        # disable calibration: '
    'no 150 ms freeze\n': ""}
SHORT_CALIBRATION = {  # the EL3356's self-calibration every 0.5 s instead of 3 min
    "      - {object: \"0x8000:01\", type: u8, value: 0}        # filter off":
    "      - {object: \"0x8000:31\", type: u16, value: 5}\n"
    "      - {object: \"0x8000:01\", type: u8, value: 0}        # filter off"}


def _open(link, bus: Path) -> tuple[EthercatBackend, dict[str, str]]:
    backend = EthercatBackend(load_bus(bus), interface=link[0])
    info = backend.open()
    return backend, info.details


def _refused(link, emu, bus: Path, match: str, safe_v: float = 0.0) -> None:
    backend = EthercatBackend(load_bus(bus), interface=link[0])
    with pytest.raises(BackendError, match=match):
        backend.open()
    backend.close()
    events = emu.stop()
    dac = [e["new"] for e in events if e["event"] == "state" and e["slave"] == 4]
    assert "OP" not in dac  # never driven by the master: the DAC at its own safe state
    assert events[-1]["drive_v"] == pytest.approx(safe_v, abs=1e-3)


def test_the_dacs_safe_state_is_read_from_the_terminal_into_the_start_record(link, emulate,
                                                                           bus_file):
    emulate()
    backend, details = _open(link, bus_file())
    backend.close()
    assert details["dac_safe_state"] == "manufacturer default, count 0 = +0 V of drive"


def test_a_dac_whose_watchdog_an_earlier_tool_disabled_is_refused(link, emulate, bus_file):
    bus = bus_file()
    emu = emulate(bus, "--fault", "preset:slave=4,index=0x4061,sub=1,value=1")
    _refused(link, emu, bus, r"slave 4 \(EL4132\): its watchdog is disabled \(0x4061:01 = 1, "
                             r"\"disable watchdog timer to set output\"\)")


def test_a_dac_whose_stored_user_default_is_not_0_v_is_refused(link, emulate, bus_file):
    bus = bus_file()
    emu = emulate(bus, "--fault", "preset:slave=4,index=0x4061,sub=2,value=1",
                  "--fault", "preset:slave=4,index=0x4063,sub=0,value=16384")
    # (the terminal puts out its stored 5 V whenever it is powered outside OP: the master can
    # only refuse to run on it)
    _refused(link, emu, bus, r"slave 4 \(EL4132\): its safe output \(user default, count 16384\) "
                             r"is \+5(\.\d+)? V of drive, not 0 V", safe_v=16384 * 10 / 32767)


def test_a_setting_the_terminal_does_not_take_is_refused_by_its_read_back(link, emulate,
                                                                         bus_file):
    bus = bus_file()
    emu = emulate(bus, "--fault", "stuck:slave=2,index=0x8000,sub=0x24")
    _refused(link, emu, bus, r"slave 2 \(EL3356-0010\): CoE 0x8000:24 reads back 5\.0, expected "
                             r"100: the terminal did not take the setting")


def test_the_load_cells_self_calibration_ends_a_run(link, emulate, bus_file):
    # every 0.5 s here the EL3356 freezes its value for 150 ms with "data invalid" set: 150 bad
    # cycles in a row, past max_bad_cycles, when nothing disables it
    bus = bus_file(**SHORT_CALIBRATION, **NO_FIXED_OUTPUTS)
    emulate(bus)
    backend, _ = _open(link, bus)
    with pytest.raises(BackendError, match=r"11 consecutive bad cycles .* last: slave 2 "
                                           r"\(EL3356-0010\) status: data invalid$"):
        for _ in range(1000):
            backend.exchange(0.5)
    backend.close()
    assert 480 < backend.stats.cycles < 520  # due after 500 frames


def test_the_bus_files_fixed_output_disables_the_self_calibration(link, emulate, bus_file):
    bus = bus_file(**SHORT_CALIBRATION)
    emulate(bus)
    backend, _ = _open(link, bus)
    for _ in range(1500):
        backend.exchange(0.5)
    backend.close()
    assert backend.stats.status_errors == 0 and backend.stats.cycles == 1500


class _LossySlave:
    """A slave whose first `lost` register reads lose their frame (pysoem: WkcError)."""

    name = "EL4132"

    def __init__(self, lost: int) -> None:
        self.lost, self.writes = lost, []

    def _fprd(self, address: int, size: int, timeout_us: int) -> bytes:
        import pysoem

        if self.lost:
            self.lost -= 1
            raise pysoem.WkcError()
        return (2498).to_bytes(size, "little")  # the ESC's default divider: 100 us a tick

    def _fpwr(self, address: int, data: bytes, timeout_us: int) -> None:
        self.writes.append((address, data))


def test_a_lost_frame_at_the_watchdog_registers_is_sent_again_then_named():
    # seen in benchmarks/ethercat.py without real-time priority: pysoem's WkcError escaped
    # open() as a traceback
    from rig.backends.ethercat import _set_watchdog

    slave = _LossySlave(lost=2)
    _set_watchdog(slave, 100.0, 2000)
    assert slave.writes == [(0x0420, (1000).to_bytes(2, "little"))]
    with pytest.raises(BackendError, match=r"slave EL4132: no answer to register 0x0400 "
                                           r"\(3 frames lost, 2000 us each\)"):
        _set_watchdog(_LossySlave(lost=3), 100.0, 2000)


SET_COUNTER = {"    counter: true          # wraps within a run: the master unwraps it\n":
               "    counter: true          # wraps within a run: the master unwraps it\n"
               '    set_counter: {request: "0x7010:03", value: "0x7010:11", done: "0x6010:03"}\n'}


@pytest.mark.parametrize("zeroed", [False, True])
def test_the_encoder_is_set_at_bring_up_so_any_start_position_reads_from_0(link, emulate,
                                                                            bus_file, zeroed):
    # an EL5101 left at 30 000 counts by earlier runs (1.5 m): the first count is taken as it is
    # (within half the counter's span of 0), unless the bus file sets the counter at bring-up
    bus = bus_file(**SET_COUNTER) if zeroed else bus_file()
    emulate(bus, "--encoder-counts", "30000")
    backend, _ = _open(link, bus)
    displacements = [backend.exchange(1.0).displacement_m for _ in range(20)]
    backend.close()
    expected = 2e-3 + (0.0 if zeroed else 30_000 * 5e-5)  # 1 V: 2 N, 2 mm; one cycle late
    assert displacements[-1] == pytest.approx(expected, abs=5e-5)


def test_a_set_counter_the_encoder_does_not_acknowledge_refuses_the_bus(link, emulate, bus_file):
    wrong = {k: v.replace('done: "0x6010:03"', 'done: "0x6010:04"') for k, v in
             SET_COUNTER.items()}  # counter underflow: never set here
    bus = bus_file(**wrong)
    emulate(bus)
    backend, _ = _open(link, bus)
    with pytest.raises(BackendError, match=r"signals\.displacement\.set_counter of slave 3 "
                                           r"\(EL5101\): 0x6010:04 not 1 after 100 frames"):
        backend.exchange(0.0)
    backend.close()
