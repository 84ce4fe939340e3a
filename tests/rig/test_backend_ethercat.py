"""rig.backends.ethercat (SOEM through pysoem) against the emulated segment on a veth pair.

Each test starts `python -m sim.ethercat` on the emulator's end of a veth pair made for this module
(root; skipped with the reason where the pair cannot be made; fixtures `link` and `emulate` in
tests/rig/conftest.py) and talks to it with the real master.
The emulator binds its static linear stand-in plant: force = 2 N/V x drive, displacement = 1 mm/N x
force, seen by the master one cycle later.

The master opens the bus file with the functional-test timing (`conftest.FUNCTIONAL_TIMING`: a
reply counts as lost after 200 ms, the watchdog is 1 s), so every count here is exact whatever the
host's load: only the injected faults lose frames. How fast and regular the bus is (lateness, round
trip, the cost of a lost frame against a kernel tick, the watchdog's reaction time) is measured in
benchmarks/ethercat.py.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from rig.backends.base import BackendError
from rig.backends.bus_check import FoundSlave, compare_slaves
from rig.backends.ethercat import BusMismatch, EthercatBackend
from rig.backends.soem_socket import new_ethercat_sockets
from rig.loop.timing import LOOP_PRIORITY, realtime_thread
from sim.schema.bus import load_bus

# one worker runs every bus test, one after another (`--dist loadgroup`): two busy-polling
# masters and their SCHED_FIFO 90 emulators at once on 2 cores starve everything else
pytestmark = pytest.mark.xdist_group("bus")

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "configs/rig/reference.yaml"
ALT = ROOT / "configs/rig/alt.yaml"
GAIN_N_PER_V, COMPLIANCE_M_PER_N = 2.0, 1e-3  # sim.ethercat.binding.LinearPlant's defaults
DRIVE_LSB_V = 10 / 32767


def _backend(link, bus: Path) -> EthercatBackend:
    return EthercatBackend(load_bus(bus), interface=link[0])


def _run(backend: EthercatBackend, drives) -> list[tuple[float, float, float, bool, int]]:
    """(drive, force, displacement, ok, bad_cycles) per exchange."""
    rows = []
    for d in drives:
        s = backend.exchange(d)
        rows.append((d, s.force_n, s.displacement_m, s.ok, s.bad_cycles))
    return rows


def _states(events: list[dict], slave: int) -> list[str]:
    return [e["new"] for e in events if e["event"] == "state" and e["slave"] == slave]


# -- scan, check, refusal ------------------------------------------------------------------------
def test_rig_bus_scan_and_check_against_the_emulated_segment(link, emulate, bus_file):
    from typer.testing import CliRunner

    from rig.cli.app import app

    emulate()
    runner = CliRunner()
    res = runner.invoke(app, ["bus", "scan", "--iface", link[0]])
    assert res.exit_code == 0, res.output
    rows = [line.split() for line in res.output.splitlines()[1:]]
    assert [(r[0], r[1], r[3]) for r in rows] == [
        ("1", "EK1100", "0x044C2C52"), ("2", "EL3356-0010", "0x0D1C3052"),
        ("3", "EL5101", "0x13ED3052"), ("4", "EL4132", "0x10243052")]
    assert {r[5] for r in rows} == {"PRE_OP"}
    res = runner.invoke(app, ["bus", "check", str(REFERENCE), "--iface", link[0]])
    assert res.exit_code == 0 and "matches (4 slaves)" in res.output, res.output
    assert "note:" not in res.output
    functional = bus_file()  # a receive timeout above the period is allowed, and said
    res = runner.invoke(app, ["bus", "check", str(functional), "--iface", link[0]])
    assert res.exit_code == 0 and "matches (4 slaves)" in res.output, res.output
    assert (f"{functional}: note: receive_timeout_us 200000 is not below the cycle period "
            "1000 us: a lost frame holds the loop for 200 cycles") in res.output
    res = runner.invoke(app, ["bus", "check", str(ALT), "--iface", link[0]])
    assert res.exit_code == 2
    assert "slave 2: expected EL3102" in res.output and "slave 4: expected EL4102" in res.output


@pytest.mark.parametrize("emulated, master_changes, match", [
    ("EK1100,EL3356-0010,EL5101,EL4102", {},
     r"slave 4: expected EL4132 \(vendor 0x00000002, product 0x10243052, revision 0x03FD0000\), "
     r"found EL4102 .*product 0x10063052"),
    ("EK1100,EL3356-0010,EL5101,EL4132", {"0x10243052": "0x10243053"},
     r"slave 4: expected EL4132 \(vendor 0x00000002, product 0x10243053, revision 0x03FD0000\), "
     r"found EL4132 \(vendor 0x00000002, product 0x10243052"),
    ("EK1100,EL3356-0010,EL5101,EL4132", {"revision: 0x04000000": "revision: 0x03FC0000"},
     r"slave 3: expected EL5101 \(vendor 0x00000002, product 0x13ED3052, "
     r"revision 0x03FC0000\), found EL5101 \(.*revision 0x04000000\)"),
    ("EK1100,EL3356-0010,EL4132", {},
     r"(?s)slave count: expected 4, found 3.*slave 3: expected EL5101"
     r".*slave 4: expected EL4132 .*found nothing"),
])
def test_a_bus_that_does_not_match_is_refused_naming_the_slave_and_nothing_is_driven(
        link, emulate, bus_file, emulated, master_changes, match):
    emu = emulate(REFERENCE, "--slaves", emulated)
    backend = _backend(link, bus_file(**master_changes))
    with pytest.raises(BusMismatch, match=match):
        backend.open()
    backend.close()
    events = emu.stop()
    for slave in range(1, len(emulated.split(",")) + 1):
        assert not {"SAFE_OP", "OP"} & set(_states(events, slave))
        assert _states(events, slave)[-1] == "INIT"
    assert events[-1]["event"] == "stopped" and events[-1]["drive_v"] == 0.0


# SOEM's scan counts the slaves with one broadcast read; a scan whose frames all go unanswered
# lasts about 2.5 s with the test timing (SOEM resends each register write every 200 ms until its
# 600 ms timeout): no reply for 3 s spoils the first scan only, for 20 s all three. With a single
# attempt (the code before the retry) the first case is refused too: the retry is what opens it.
@pytest.mark.parametrize("mute_ms, attempts, match", [
    (3000, 1, r"(?s)slave count: expected 4, found 0"),
    (3000, 3, None),
    (20000, 3, r"(?s)slave count: expected 4, found 0.*slave 1: expected EK1100 .*found nothing"),
])
def test_a_bus_scan_that_loses_its_frames_is_read_again(link, emulate, bus_file, monkeypatch,
                                                        mute_ms, attempts, match):
    import rig.backends.ethercat

    monkeypatch.setattr(rig.backends.ethercat, "_IDENTITY_ATTEMPTS", attempts)
    emulate(REFERENCE, "--fault", f"mute:ms={mute_ms}")
    backend = _backend(link, bus_file())
    if match is None:
        info = backend.open()
        assert "EK1100, EL3356-0010, EL5101, EL4132" in info.description
        assert all(row[3] for row in _run(backend, [1.0] * 50))  # it exchanges
    else:
        with pytest.raises(BusMismatch, match=match):
            backend.open()
    backend.close()


def test_compare_slaves_lists_every_difference():
    # the bus file pins each revision; without the pins any revision is accepted
    expected = [s.model_copy(update={"revision": None}) for s in load_bus(REFERENCE).slaves]
    found = [FoundSlave(i + 1, s.name, s.vendor_id, s.product_code, 0x10) for i, s in
             enumerate(expected)]
    assert compare_slaves(expected, found) == []
    assert compare_slaves(expected, [*found[:3], FoundSlave(4, "EL4132", 2, 1, 0)]) == [
        "slave 4: expected EL4132 (vendor 0x00000002, product 0x10243052), found EL4132 "
        "(vendor 0x00000002, product 0x00000001, revision 0x00000000)"]
    with_rev = [expected[0].model_copy(update={"revision": 0x11}), *expected[1:]]
    assert compare_slaves(with_rev, found)[0].startswith("slave 1: expected EK1100 (vendor "
                                                         "0x00000002, product 0x044C2C52, "
                                                         "revision 0x00000011)")
    assert compare_slaves(expected, [*found, found[0]]) == [
        "slave count: expected 4, found 5", "slave 5: expected nothing, found "
        "EK1100 (vendor 0x00000002, product 0x044C2C52, revision 0x00000010)"]


# -- the cycle -------------------------------------------------------------------------------------
def test_exchange_returns_the_plant_one_cycle_later_with_calibration_and_saturation(link,
                                                                                    emulate,
                                                                                    bus_file):
    import math

    emulate()
    backend = _backend(link, bus_file())
    info = backend.open()
    assert (info.kind, info.details["expected_wkc"], info.drive_limit_v) == ("ethercat", "8",
                                                                             pytest.approx(10.0))
    drives = [0.0] + [6.0 * math.sin(2 * math.pi * k / 250) for k in range(1000)] + [15.0, 0.0,
                                                                                     -15.0, 0.0]
    rows = _run(backend, drives)
    backend.close()
    backend.close()
    assert all(r[3] for r in rows) and backend.stats.lost_frames == 0
    for drive_prev, (_, force, disp, _, _) in ((rows[k - 1][0], rows[k])
                                               for k in range(1, len(rows))):
        dac = max(-10.0, min(10.0, drive_prev))
        assert force == pytest.approx(GAIN_N_PER_V * dac, abs=GAIN_N_PER_V * DRIVE_LSB_V + 1e-3)
        assert disp == pytest.approx(COMPLIANCE_M_PER_N * force, abs=5e-5)
    assert rows[-3][1] == pytest.approx(20.0, abs=1e-3)   # +15 V saturated to +10 V
    assert rows[-1][1] == pytest.approx(-20.0, abs=1e-3)
    assert backend.stats.cycles == len(drives)


def test_a_wrapping_encoder_counter_is_unwrapped(link, emulate, bus_file):
    bus = bus_file(**{"scale: 5.0e-5": "scale: 1.0e-7"})  # 0.1 um per count
    emulate(bus)
    backend = _backend(link, bus)
    backend.open()
    drives = [9.0 * k / 1500 for k in range(1501)] + [9.0 * (1 - k / 1500) for k in range(1501)]
    rows = _run(backend, drives)
    backend.close()
    peak = max(r[2] for r in rows)
    assert peak > 2 * 65536 * 1e-7  # the 16-bit counter wrapped twice on the way up
    assert all(r[3] for r in rows)
    for k in range(1, len(rows)):
        expected = COMPLIANCE_M_PER_N * GAIN_N_PER_V * rows[k - 1][0]
        assert rows[k][2] == pytest.approx(expected, abs=2e-3 * DRIVE_LSB_V + 2e-7)


# -- faults ----------------------------------------------------------------------------------------
def test_lost_frames_at_cycle_n_are_counted_and_the_run_goes_on(link, emulate, bus_file):
    emulate(REFERENCE, "--fault", "lose:at=100,count=4")
    backend = _backend(link, bus_file())
    backend.open()
    rows = _run(backend, [1.0] * 300)
    backend.close()
    bad = [r[4] for r in rows]
    assert backend.stats.lost_frames == 4 and backend.stats.wkc_errors == 0
    first = bad.index(1)  # the 4 lost frames, counted in a row, then good cycles again
    assert bad[first:first + 5] == [1, 2, 3, 4, 0] and sum(1 for b in bad if b) == 4
    assert all(r[1:3] == rows[first - 1][1:3] for r in rows[first:first + 4])  # last good values
    assert rows[-1][3] and rows[-1][1] == pytest.approx(2.0, abs=1e-3)


def test_random_frame_losses_are_counted_within_the_limit(link, emulate, bus_file):
    emulate(REFERENCE, "--fault", "lose:probability=0.01", "--seed", "5")
    backend = _backend(link, bus_file())
    backend.open()
    rows = _run(backend, [1.0] * 1000)
    backend.close()
    assert 2 <= backend.stats.lost_frames <= 30 and backend.stats.wkc_errors == 0
    assert sum(not r[3] for r in rows) == backend.stats.lost_frames


def test_more_consecutive_bad_cycles_than_allowed_end_the_run(link, emulate, bus_file):
    emu = emulate(REFERENCE, "--fault", "lose:at=100,count=30")
    backend = _backend(link, bus_file())
    backend.open()
    with pytest.raises(BackendError, match=r"11 consecutive bad cycles \(max_bad_cycles = 10\); "
                                           r"last: no frame returned"):
        _run(backend, [1.0] * 300)
    backend.close()
    events = emu.stop()
    assert _states(events, 4)[-1] == "INIT" and events[-1]["drive_v"] == 0.0


def _paced(backend: EthercatBackend, n: int, period_s: float = 1e-3) -> None:
    """`n` exchanges at 1 V, one per `period_s` as the loop paces them (absolute deadlines, late
    cycles back to back), on a thread at the loop's SCHED_FIFO priority as in `rig.loop.cycle`."""
    failed: list[BaseException] = []

    def cycles() -> None:
        realtime_thread(LOOP_PRIORITY)
        t_next = time.perf_counter()
        try:
            for _ in range(n):
                backend.exchange(1.0)
                t_next += period_s
                time.sleep(max(0.0, t_next - time.perf_counter()))
        except BaseException as exc:  # re-raised on the test's thread
            failed.append(exc)

    thread = threading.Thread(target=cycles)
    thread.start()
    thread.join()
    if failed:
        raise failed[0]


@pytest.mark.parametrize("delay_ms, lost", [(20, 0), (300, 5)])
def test_a_late_reply_is_taken_within_the_receive_timeout_and_lost_after_it(link, emulate,
                                                                           bus_file, delay_ms,
                                                                           lost):
    # five late replies, 50 frames apart, against a receive timeout of 200 ms. 300 ms late: that
    # reply is lost; the next frame, sent at the timeout, is served when the emulator wakes,
    # 100 ms after it was sent, and taken (SOEM drops the stale reply by its frame index)
    late = [a for at in range(60, 300, 50)
            for a in ("--fault", f"late:delay_us={delay_ms * 1000},at={at}")]
    emu = emulate(REFERENCE, *late)
    backend = _backend(link, bus_file())
    backend.open()
    _paced(backend, 330)
    backend.close()
    st = backend.stats
    assert (st.lost_frames, st.wkc_errors, st.late_replies) == (lost, 0, 0), st
    assert emu.stop()[-1]["late"] == 5


def test_soems_socket_is_made_non_blocking_and_the_master_cycles_on_it(link, emulate, bus_file):
    # with SOEM's own blocking socket (SO_RCVTIMEO 1 us) a lost frame costs a kernel tick, not
    # receive_timeout_us (rig.backends.soem_socket); that cost is measured against the blocking
    # socket in benchmarks/ethercat.py (`lost_frame_cost`)
    emulate(REFERENCE, "--fault", "lose:at=100,count=3")
    backend = _backend(link, bus_file())
    (fd,) = new_ethercat_sockets(backend.open)
    assert fcntl.fcntl(fd, fcntl.F_GETFL) & os.O_NONBLOCK
    rows = _run(backend, [1.0] * 200)
    backend.close()
    assert backend.stats.lost_frames == 3 and sum(not r[3] for r in rows) == 3


@pytest.mark.parametrize("fault, match", [
    ("pull:slave=3,at=100", r"working counter 3, expected 8: slave 3 \(EL5101\) does not answer "
                            r".*; slave 4 \(EL4132\) does not answer"),
    ("safeop:slave=4,at=100,code=0x1A", r"working counter 6, expected 8: slave 4 \(EL4132\) left "
                                        r"OP: SAFE_OP\+ERROR, AL status code 0x001A"),
])
def test_a_slave_lost_or_out_of_op_is_reported_at_the_first_bad_cycle(link, emulate, bus_file,
                                                                      fault, match):
    emulate(REFERENCE, "--fault", fault)
    backend = _backend(link, bus_file())
    backend.open()
    with pytest.raises(BackendError, match=match):
        _run(backend, [1.0] * 300)
    assert backend.stats.wkc_errors == 1  # the AL states are read at the first one
    backend.close()


_MASTER = """
import sys, time
from rig.backends.ethercat import EthercatBackend
from sim.schema.bus import load_bus
b = EthercatBackend(load_bus(sys.argv[1]), interface=sys.argv[2])
b.open()
k = 0
while True:
    s = b.exchange(5.0)
    k += 1
    if k == 300:
        print(f"cycling {s.force_n}", flush=True)
    time.sleep(0.0008)
"""


def test_a_killed_master_leaves_the_dac_at_0_v_after_the_watchdog_time(link, emulate, bus_file):
    emu = emulate()
    bus = bus_file()
    master = subprocess.Popen([sys.executable, "-c", _MASTER, str(bus), link[0]], cwd=ROOT,
                              stdout=subprocess.PIPE, text=True)
    try:
        line = master.stdout.readline()
        assert line.startswith("cycling"), line
        assert float(line.split()[1]) == pytest.approx(GAIN_N_PER_V * 5.0, abs=1e-3)
        master.send_signal(signal.SIGKILL)
    finally:
        master.kill()
        master.wait()
    watchdog = emu.wait_for("watchdog", timeout_s=10.0, slave=4)
    assert (watchdog["name"], watchdog["drive_v"]) == ("EL4132", 0.0)
    # not before the watchdog time (1 s here); how soon after it: benchmarks/ethercat.py
    assert watchdog["since_output_s"] >= load_bus(bus).watchdog_ms * 1e-3
    assert "SAFE_OP+ERROR" in _states(emu.events(), 4)


# -- proof by SOEM's own programs (conftest.soem_tools) ------------------------------------------
def _slaveinfo_sections(text: str) -> dict[int, str]:
    """slaveinfo's output by slave position."""
    parts = text.split("\nSlave:")[1:]
    return {int(p.split("\n", 1)[0]): p for p in parts}


def test_soems_slaveinfo_sees_coe_reads_the_dictionary_and_maps_the_pdos_from_it(
        link, emulate, soem_tools):
    emulate()
    # slaveinfo reads one option (its argv[2]): the dictionary and the mapping in two runs
    runs = {option: subprocess.run([str(soem_tools / "slaveinfo"), link[0], option],
                                   capture_output=True, text=True, timeout=120)
            for option in ("-sdo", "-map")}
    for done in runs.values():
        assert done.returncode == 0, done.stderr
        assert "4 slaves found and configured." in done.stdout
    sdo, mapped = (_slaveinfo_sections(runs[o].stdout) for o in ("-sdo", "-map"))
    slaves = {k: sdo[k] + mapped[k] for k in sdo}
    assert sorted(slaves) == [1, 2, 3, 4]
    assert "MBX protocols : 00" in slaves[1] and "CoE details: 00" in slaves[1]  # the coupler
    # SOEM's topology from the DL status: the terminals on the coupler's port 1, a line
    assert all("Activeports:1.1.0.0" in slaves[k] for k in (1, 2, 3))
    assert "Activeports:1.0.0.0" in slaves[4]
    bus = load_bus(REFERENCE)
    sizes = {2: (16, 48), 3: (32, 48), 4: (32, 0)}  # (output, input) bits: the default PDOs
    for position, (out_bits, in_bits) in sizes.items():
        text = slaves[position]
        spec = bus.slaves[position - 1]
        assert f"Name:{spec.name}" in text
        assert "MBX length wr: 128 rd: 128 MBX protocols : 04" in text
        assert "CoE details: 07" in text and "CoE Object Description found" in text
        assert f"Output size: {out_bits}bits" in text and f"Input size: {in_bits}bits" in text
        assert '0x1018      "Identity"' in text
        assert f"0x{spec.product_code:08x} / {spec.product_code}" in text
        assert "PDO mapping according to CoE" in text
    # each signal sits where SOEM's own mapping (read from CoE) puts its object, and our master,
    # reading the mapping itself, placed it there too
    backend = _backend(link, REFERENCE)
    backend.open()
    placed = {"force": backend._force.offset, "displacement": backend._disp.offset,
              "drive": backend._drive.offset}
    backend.close()
    for key, position, bits in (("force", 2, "0x20"), ("displacement", 3, "0x10"),
                                ("drive", 4, "0x10")):
        index, sub = getattr(bus.signals, key).object.split(":")
        text = mapped[position]
        line = next(x for x in text.splitlines() if f"{index}:0x{sub} {bits}" in x)
        address = int(line.split("]")[0].strip(" [").split(".")[0], 16)
        kind = "Ty:01" if key != "drive" else "Ty:02"
        fmmu = next(x for x in text.splitlines() if x.startswith(" FMMU") and kind in x)
        start = int(fmmu.split("Ls:")[1].split()[0], 16)
        assert address - start == placed[key], (key, line, fmmu, placed)


def test_soems_simple_test_reaches_op_and_exchanges_process_data(link, emulate, soem_tools):
    emulate()
    proc = subprocess.Popen([str(soem_tools / "simple_test"), link[0]], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    seen: list[str] = []
    try:
        for line in proc.stdout:  # type: ignore[union-attr]
            seen.append(line)
            if "Processdata cycle" in line and "WKC 8" in line:
                break
    finally:
        proc.kill()
        proc.wait()
    text = "".join(seen)
    assert "4 slaves found and configured." in text
    assert "Operational state reached for all slaves." in text, text
    assert "Calculated workcounter 8" in text


@pytest.mark.parametrize("counts", [-9, 9])
def test_an_encoder_that_starts_off_zero_reads_its_position_from_the_first_frame(
        link, emulate, bus_file, counts):
    # the EL5101 keeps its count: at rest at -9 counts its u16 counter reads 65527, which the
    # first sample once took as +3.276 m (0.05 mm a count), past any displacement limit
    emulate(REFERENCE, "--encoder-counts", str(counts))
    backend = _backend(link, bus_file())
    backend.open()
    rows = _run(backend, [0.0] * 5)
    backend.close()
    assert all(r[2] == pytest.approx(counts * 5e-5, abs=1e-12) for r in rows), rows


# -- CoE: the bus file's start-up writes and records --------------------------------------------
LEGACY_EL5101 = {
    "  - {name: EL5101, vendor_id: 0x00000002, product_code: 0x13ED3052, revision: 0x04000000}\n": (
        "  - name: EL5101\n    vendor_id: 0x00000002\n    product_code: 0x13ED3052\n"
        "    revision: 0x04000000\n"
        "    startup:\n"
        "      - {object: \"0x1C12:00\", type: u8, value: 0}\n"
        "      - {object: \"0x1C12:01\", type: u16, value: 0x1600}\n"
        "      - {object: \"0x1C12:00\", type: u8, value: 1}\n"
        "      - {object: \"0x1C13:00\", type: u8, value: 0}\n"
        "      - {object: \"0x1C13:01\", type: u16, value: 0x1A00}\n"
        "      - {object: \"0x1C13:00\", type: u8, value: 1}\n"),
    'object: "0x6010:11"    # Counter value': 'object: "0x6000:02"    # legacy Value',
}
"""The EL5101 switched to its legacy (MDP 510) PDOs by assignment: u8 status, u16 value 0x6000:02
at byte 1 (the master finds it there in the mapping it reads)."""


@pytest.mark.parametrize("legacy", [False, True], ids=["mdp511", "legacy"])
def test_the_encoder_reads_right_in_its_default_and_in_its_legacy_layout(link, emulate,
                                                                         bus_file, legacy):
    bus = bus_file(**(LEGACY_EL5101 if legacy else {}))
    emulate(bus)
    backend = _backend(link, bus)
    backend.open()
    sizes = [len(s.input) for s in backend._master.slaves]  # what SOEM mapped from CoE
    rows = _run(backend, [2.5] * 20)
    backend.close()
    assert sizes == [0, 6, 5 if legacy else 6, 0]
    expected = COMPLIANCE_M_PER_N * GAIN_N_PER_V * 2.5  # 5 mm
    assert rows[-1][2] == pytest.approx(expected, abs=5e-5)


def test_the_load_cells_settings_are_read_into_the_start_record(link, emulate, bus_file):
    emulate()
    backend = _backend(link, bus_file())
    info = backend.open()
    backend.close()
    assert info.details["coe"] == ("slave 2 (EL3356-0010): 0x8000:23=2 0x8000:24=100 0x8000:25=0 "
                                   "0x8000:27=1000 0x8000:01=0 0x8000:11=0")


def test_a_wrong_nominal_load_reads_a_wrong_force_and_the_start_record_shows_it(link, emulate,
                                                                             bus_file):
    # the EL3356 scales its value by its 0x8000 settings: a bus file that writes a nominal load
    # of 200 N for the 100 N cell reads twice the force, and its record says 0x8000:24=200
    bus = bus_file(**{"value: 100.0}   # nominal load": "value: 200.0}   # nominal load"})
    emulate(REFERENCE)
    backend = _backend(link, bus)
    info = backend.open()
    rows = _run(backend, [1.0] * 5)
    backend.close()
    assert "0x8000:24=200 " in info.details["coe"]
    assert rows[-1][1] == pytest.approx(2 * GAIN_N_PER_V * 1.0, abs=2e-3)


def test_a_coe_write_the_slave_refuses_refuses_the_bus_naming_the_abort(link, emulate,
                                                                       bus_file):
    bus = bus_file(**{"  # scale factor: N -> mN\n": "  # scale factor: N -> mN\n"
                      "      - {object: \"0x8000:99\", type: u8, value: 1}\n"})
    emu = emulate(bus)
    backend = _backend(link, bus)
    with pytest.raises(BackendError, match=r"slave 2 \(EL3356-0010\): CoE write 0x8000:99 = 1 "
                                           r"\(u8\) refused: SDO abort 0x06090011 \(Subindex "
                                           r"does not exist\)"):
        backend.open()
    backend.close()
    events = emu.stop()
    # nothing driven: the DAC never in OP (SOEM's config_map had taken the bus to SAFE_OP,
    # where outputs stay at their safe state, before pysoem raised the hook's error)
    assert "OP" not in _states(events, 4) and _states(events, 4)[-1] == "INIT"
    assert events[-1]["drive_v"] == 0.0


def test_the_biased_dac_is_configured_to_put_out_0_v_of_drive_outside_op(link, emulate):
    # alt.yaml: an EL4102 into an amplifier biased at 5 V; its manufacturer default outside OP is
    # 0 V at the terminal, -5 V of drive, until the master sets the user default over CoE
    emu = emulate(ALT)
    assert emu.wait_for("ready")["slaves"][3] == "EL4102"
    backend = _backend(link, ALT)
    backend.open()
    _run(backend, [1.0] * 10)
    backend.close()
    events = emu.stop()
    assert events[-1]["event"] == "stopped"
    assert events[-1]["drive_v"] == pytest.approx(0.0, abs=10 / 32767)


def test_a_lost_sync_manager_write_is_brought_up_again(link, emulate) -> None:
    """SOEM's config_map does not check its SM2 write: lost once (seen in a stress run: the
    EL4102 refused SAFE_OP with 0x001D), the bring-up is made again and the bus runs."""
    emu = emulate(ALT, "--fault", "smlost:slave=4,sm=2,count=1")
    backend = _backend(link, ALT)
    backend.open()  # raised BackendError (0x001D) before the bring-up was made again
    _run(backend, [1.0] * 10)
    backend.close()
    events = emu.stop()
    assert events[-1]["event"] == "stopped"
    assert "OP" in _states(events, 4)  # the DAC reached OP on the second bring-up


@pytest.mark.parametrize("count", [3, 30])
def test_a_status_bit_of_the_load_cell_makes_the_cycle_bad_and_is_named(link, emulate,
                                                                        bus_file, count):
    # reference.yaml declares the EL3356's overrange, data invalid and error bits (0x1A00)
    emulate(REFERENCE, "--fault", f"status:slave=2,byte=0,bit=3,at=100,count={count}")
    backend = _backend(link, bus_file())
    backend.open()
    if count == 3:
        rows = _run(backend, [1.0] * 300)
        backend.close()
        assert backend.stats.status_errors == 3 and backend.stats.lost_frames == 0
        assert max(r[4] for r in rows) == 3 and rows[-1][3]
        assert backend._sample.why == "slave 2 (EL3356-0010) status: data invalid"
    else:
        with pytest.raises(BackendError, match=r"11 consecutive bad cycles \(max_bad_cycles = "
                                               r"10\); last: slave 2 \(EL3356-0010\) status: data "
                                               r"invalid$"):
            _run(backend, [1.0] * 300)
        backend.close()


def test_wiresharks_dissector_decodes_the_bring_up_and_the_cycle(link, emulate, bus_file,
                                                                 tmp_path):
    # Wireshark's EtherCAT dissector (Debian's tshark) over a capture on the master's end: no
    # malformed frame, the mailbox frames decoded as CoE SDO, every returned LRW with the WKC a
    # real segment of these four slaves returns (in OP 8: 3 with outputs x 2 + 2 with inputs)
    capture = tmp_path / "bus.pcapng"
    tshark = subprocess.Popen(["tshark", "-i", link[0], "-w", str(capture)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        for line in tshark.stderr:  # type: ignore[union-attr]
            if "Capturing on" in line:
                break
        emulate()
        backend = _backend(link, bus_file())
        backend.open()
        _run(backend, [1.0] * 200)
        backend.close()
        time.sleep(0.5)  # the last frames reach the capture file
    finally:
        tshark.send_signal(signal.SIGINT)
        tshark.wait(timeout=30)

    def fields(display_filter: str, *names: str) -> list[list[str]]:
        done = subprocess.run(["tshark", "-r", str(capture), "-Y", display_filter, "-T",
                               "fields", *(a for n in names for a in ("-e", n))],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        return [line.split("\t") for line in done.stdout.splitlines()]

    assert len(fields("ecat", "frame.number")) > 400
    assert fields("_ws.malformed", "frame.number") == []
    sdo = fields("ecat_mailbox.coe", "frame.number")
    assert len(sdo) >= 20  # the mapping SOEM reads from CoE, the load cell's record
    # the returned LRWs in frame order: in SAFE_OP (the priming exchange) 2 (inputs only), from
    # OP on 8
    wkcs = [row[0] for row in fields("ecat.cmd == 12 && eth.src == 03:01:01:01:01:01",
                                     "ecat.cnt")]
    first_op = wkcs.index("8")
    assert set(wkcs[:first_op]) <= {"2"} and set(wkcs[first_op:]) == {"8"}
    assert len(wkcs[first_op:]) >= 200
