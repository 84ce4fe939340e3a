"""rig.backends.ethercat (SOEM through pysoem) against the emulated segment on a veth pair.

Each test starts `python -m sim.ethercat` on the emulator's end of a veth pair made for this module
(root; skipped with the reason where the pair cannot be made; fixtures `link` and `emulate` in
tests/rig/conftest.py) and talks to it with the real master.
The emulator binds its static linear stand-in plant: force = 2 N/V x drive, displacement = 1 mm/N x
force, seen by the master one cycle later.
"""

from __future__ import annotations

import signal
import socket
import statistics
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from rig.backends.base import BackendError
from rig.backends.ethercat import BusMismatch, EthercatBackend
from rig.backends.soem_socket import new_ethercat_sockets, set_nonblocking
from rig.bus_config import FoundSlave, compare_slaves, load_bus
from rig.timing import LOOP_PRIORITY, realtime_thread

# one worker runs every bus test, one after another (`--dist loadgroup`): two busy-polling
# masters and their SCHED_FIFO 90 emulators at once on 2 cores stalled a run past the slaves'
# 100 ms watchdog in a stress run
pytestmark = pytest.mark.xdist_group("bus")

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "configs/rig/reference.yaml"
ALT = ROOT / "configs/rig/alt.yaml"
GAIN_N_PER_V, COMPLIANCE_M_PER_N = 2.0, 1e-3  # sim.ethercat.binding.LinearPlant's defaults
DRIVE_LSB_V = 10 / 32767


def _backend(link, bus: Path = REFERENCE) -> EthercatBackend:
    return EthercatBackend(load_bus(bus), interface=link[0])


def _variant(tmp_path: Path, source: Path = REFERENCE, **changes: str) -> Path:
    text = source.read_text(encoding="utf-8")
    for old, new in changes.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "bus.yaml"
    path.write_text(text, encoding="utf-8")
    return path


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
def test_rig_bus_scan_and_check_against_the_emulated_segment(link, emulate):
    from typer.testing import CliRunner

    from rig.cli import app

    emulate()
    runner = CliRunner()
    res = runner.invoke(app, ["bus", "scan", "--iface", link[0]])
    assert res.exit_code == 0, res.output
    rows = [line.split() for line in res.output.splitlines()[1:]]
    assert [(r[0], r[1], r[3]) for r in rows] == [
        ("1", "EK1100", "0x044C2C52"), ("2", "EL3356", "0x0D1C3052"),
        ("3", "EL5101", "0x13ED3052"), ("4", "EL4132", "0x10243052")]
    assert {r[5] for r in rows} == {"PRE_OP"}
    res = runner.invoke(app, ["bus", "check", str(REFERENCE), "--iface", link[0]])
    assert res.exit_code == 0 and "matches (4 slaves)" in res.output, res.output
    res = runner.invoke(app, ["bus", "check", str(ALT), "--iface", link[0]])
    assert res.exit_code == 2
    assert "slave 2: expected EL3102" in res.output and "slave 4: expected EL4102" in res.output


@pytest.mark.parametrize("emulated, master_changes, match", [
    ("EK1100,EL3356,EL5101,EL4102", {}, r"slave 4: expected EL4132 \(vendor 0x00000002, product "
                                        r"0x10243052\), found EL4102 .*product 0x10063052"),
    ("EK1100,EL3356,EL5101,EL4132", {"0x10243052": "0x10243053"},
     r"slave 4: expected EL4132 \(vendor 0x00000002, product 0x10243053\), found EL4132 "
     r"\(vendor 0x00000002, product 0x10243052"),
    ("EK1100,EL3356,EL4132", {}, r"(?s)slave count: expected 4, found 3.*slave 3: expected EL5101"
                                 r".*slave 4: expected EL4132 .*found nothing"),
])
def test_a_bus_that_does_not_match_is_refused_naming_the_slave_and_nothing_is_driven(
        link, emulate, tmp_path, emulated, master_changes, match):
    emu = emulate(REFERENCE, "--slaves", emulated)
    backend = _backend(link, _variant(tmp_path, **master_changes))
    with pytest.raises(BusMismatch, match=match):
        backend.open()
    backend.close()
    events = emu.stop()
    for slave in range(1, len(emulated.split(",")) + 1):
        assert not {"SAFE_OP", "OP"} & set(_states(events, slave))
        assert _states(events, slave)[-1] == "INIT"
    assert events[-1]["event"] == "stopped" and events[-1]["drive_v"] == 0.0


# SOEM's scan counts the slaves with one broadcast read that it resends for 20 ms (after about
# 5 ms of resets): no reply for 40 ms spoils the first scan only, for 1 s every one of the three
@pytest.mark.parametrize("mute_ms, match", [
    (40, None),
    (1000, r"(?s)slave count: expected 4, found 0.*slave 1: expected EK1100 .*found nothing"),
])
def test_a_bus_scan_that_loses_its_frames_is_read_again(link, emulate, mute_ms, match):
    emulate(REFERENCE, "--fault", f"mute:ms={mute_ms}")
    backend = _backend(link)
    if match is None:
        info = backend.open()
        assert "EK1100, EL3356, EL5101, EL4132" in info.description
        assert sum(row[3] for row in _run(backend, [1.0] * 50)) >= 40  # it exchanges
    else:
        with pytest.raises(BusMismatch, match=match):
            backend.open()
    backend.close()


def test_compare_slaves_lists_every_difference():
    expected = load_bus(REFERENCE).slaves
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
                                                                                    emulate):
    import math

    emulate()
    backend = _backend(link)
    info = backend.open()
    assert (info.kind, info.details["expected_wkc"], info.drive_limit_v) == ("ethercat", "8",
                                                                             pytest.approx(10.0))
    drives = [0.0] + [6.0 * math.sin(2 * math.pi * k / 250) for k in range(1000)] + [15.0, 0.0,
                                                                                     -15.0, 0.0]
    rows = _run(backend, drives)
    backend.close()
    backend.close()
    pairs = [(rows[k - 1][0], rows[k]) for k in range(2, len(rows)) if rows[k][3]
             and rows[k - 1][3]]
    assert len(pairs) > 0.98 * len(rows)
    for drive_prev, (_, force, disp, _, _) in pairs:
        dac = max(-10.0, min(10.0, drive_prev))
        assert force == pytest.approx(GAIN_N_PER_V * dac, abs=GAIN_N_PER_V * DRIVE_LSB_V + 1e-3)
        assert disp == pytest.approx(COMPLIANCE_M_PER_N * force, abs=5e-5)
    assert rows[-3][1] == pytest.approx(20.0, abs=1e-3)   # +15 V saturated to +10 V
    assert rows[-1][1] == pytest.approx(-20.0, abs=1e-3)
    assert backend.stats.cycles == len(drives)


def test_a_wrapping_encoder_counter_is_unwrapped(link, emulate, tmp_path):
    bus = _variant(tmp_path, **{"scale: 5.0e-5": "scale: 1.0e-7"})  # 0.1 um per count
    emulate(bus)
    backend = _backend(link, bus)
    backend.open()
    drives = [9.0 * k / 1500 for k in range(1501)] + [9.0 * (1 - k / 1500) for k in range(1501)]
    rows = _run(backend, drives)
    backend.close()
    peak = max(r[2] for r in rows)
    assert peak > 2 * 65536 * 1e-7  # the 16-bit counter wrapped twice on the way up
    for k in range(1, len(rows)):
        if rows[k][3]:
            expected = COMPLIANCE_M_PER_N * GAIN_N_PER_V * rows[k - 1][0]
            assert rows[k][2] == pytest.approx(expected, abs=2e-3 * DRIVE_LSB_V + 2e-7)


# -- faults ----------------------------------------------------------------------------------------
def test_lost_frames_at_cycle_n_are_counted_and_the_run_goes_on(link, emulate):
    emulate(REFERENCE, "--fault", "lose:at=100,count=4")
    backend = _backend(link)
    backend.open()
    rows = _run(backend, [1.0] * 300)
    backend.close()
    bad = [r[4] for r in rows]
    assert backend.stats.lost_frames >= 4
    # the 4 lost frames show as bad cycles, counted in a row; under load a late reply can split
    # the run of bad cycles (a stale frame arriving in between), never hide one
    assert sum(1 for b in bad if b) >= 4 and 1 <= max(bad) < 10
    assert rows[-1][3] and rows[-1][1] == pytest.approx(2.0, abs=1e-3)


def test_random_frame_losses_are_counted_within_the_limit(link, emulate):
    emulate(REFERENCE, "--fault", "lose:probability=0.02", "--seed", "5")
    backend = _backend(link)
    backend.open()
    rows = _run(backend, [1.0] * 2000)
    backend.close()
    assert 10 <= backend.stats.lost_frames <= 100
    assert sum(not r[3] for r in rows) == backend.stats.lost_frames + backend.stats.wkc_errors


def test_more_consecutive_bad_cycles_than_allowed_end_the_run(link, emulate):
    emu = emulate(REFERENCE, "--fault", "lose:at=100,count=30")
    backend = _backend(link)
    backend.open()
    with pytest.raises(BackendError, match=r"11 consecutive bad cycles \(max_bad_cycles = 10\); "
                                           r"last: no frame returned"):
        _run(backend, [1.0] * 300)
    backend.close()
    events = emu.stop()
    assert _states(events, 4)[-1] == "INIT" and events[-1]["drive_v"] == 0.0


def _paced(backend: EthercatBackend, n: int, period_s: float = 1e-3) -> list[float]:
    """`n` exchanges at 1 V, one per `period_s` as the loop paces them, on a thread at the loop's
    SCHED_FIFO priority as in `rig.loop` (a normal-priority master descheduled past its receive
    timeout loses frames on a loaded box: seen in 1 of 6 stress runs); wall time of each, s."""
    times: list[float] = []
    failed: list[BaseException] = []

    def cycles() -> None:
        realtime_thread(LOOP_PRIORITY)
        t_next = time.perf_counter()
        try:
            for _ in range(n):
                t0 = time.perf_counter()
                backend.exchange(1.0)
                times.append(time.perf_counter() - t0)
                t_next += period_s
                time.sleep(max(0.0, t_next - time.perf_counter()))
        except BaseException as exc:  # re-raised on the test's thread
            failed.append(exc)

    thread = threading.Thread(target=cycles)
    thread.start()
    thread.join()
    if failed:
        raise failed[0]
    return times


@pytest.mark.parametrize("delay_us, lost", [(200, False), (3000, True)])
def test_a_late_reply_is_taken_within_the_receive_timeout_and_lost_after_it(link, emulate,
                                                                           delay_us, lost):
    # five late replies, 50 frames apart
    late = [a for at in range(60, 300, 50)
            for a in ("--fault", f"late:delay_us={delay_us},at={at}")]
    emu = emulate(REFERENCE, *late)
    backend = _backend(link)
    backend.open()
    _paced(backend, 330)
    backend.close()
    st = backend.stats
    if lost:  # the frames sent while the emulator sleeps 3 ms come back late too: a few lost
        assert 5 <= st.lost_frames <= 30, st
    else:     # 200 us + the round trip is within receive_timeout_us (700 us); one reply late by
        # another 400 us on a loaded box (seen in 1 of 6 stress runs) is tolerated, not five
        assert st.lost_frames <= 1, st
    assert emu.stop()[-1]["late"] == 5


def _kernel_wait_s() -> float:
    """Shortest of 10 empty `recv`s on a packet socket with SOEM's 1 us SO_RCVTIMEO, s.

    The kernel rounds the timeout up to whole jiffies and a wait ends on a tick, so one wait
    takes one to three jiffies (4-12 ms at HZ 250, seen in CI): the shortest is the floor that
    every blocking wait reaches, the median is not (it mixes 8 and 12 ms waits).
    """
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(0x88B5))  # unused type
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, struct.pack("ll", 0, 1))
        waits = []
        for _ in range(10):
            t0 = time.perf_counter()
            with pytest.raises(BlockingIOError):
                sock.recv(64)
            waits.append(time.perf_counter() - t0)
        return min(waits)
    finally:
        sock.close()


def test_a_lost_frame_costs_the_receive_timeout_not_a_kernel_tick(link, emulate):
    # SOEM's socket is non-blocking (rig.backends.soem_socket): its receive loop polls until
    # receive_timeout_us. The same master with the socket made blocking again (SOEM's own
    # setting, SO_RCVTIMEO 1 us) waits a kernel tick in recv instead: compared in one run.
    # 20 lost frames in each half, 5 in a row at most (max_bad_cycles = 10)
    windows = [*range(60, 180, 30), *range(260, 380, 30)]
    emulate(REFERENCE, *(a for at in windows for a in ("--fault", f"lose:at={at},count=5")))
    backend = _backend(link)
    timeout_s = backend.config.receive_timeout_us * 1e-6
    (fd,) = new_ethercat_sockets(backend.open)
    patched = _paced(backend, 200)
    n_patched = backend.stats.lost_frames
    set_nonblocking(fd, False)
    unpatched = _paced(backend, 200)
    backend.close()
    assert n_patched >= 20 and backend.stats.lost_frames - n_patched >= 20  # load: a few more
    # the 20 lost frames are the slowest exchanges of each half
    fast, slow = sorted(patched)[-20:], sorted(unpatched)[-20:]
    assert timeout_s <= statistics.median(fast) < timeout_s + 1e-3, fast
    tick_s = _kernel_wait_s()
    if tick_s < 3 * timeout_s:
        pytest.skip(f"this kernel's blocking wait ({tick_s * 1e3:.2f} ms) is too close to the "
                    f"receive timeout ({timeout_s * 1e3:.2f} ms) to tell the two paths apart")
    assert statistics.median(slow) >= 0.9 * tick_s, (slow, tick_s)


@pytest.mark.parametrize("fault, match", [
    ("pull:slave=3,at=100", r"working counter 3, expected 8: slave 3 \(EL5101\) does not answer "
                            r".*; slave 4 \(EL4132\) does not answer"),
    ("safeop:slave=4,at=100,code=0x1A", r"working counter 6, expected 8: slave 4 \(EL4132\) left "
                                        r"OP: SAFE_OP\+ERROR, AL status code 0x001A"),
])
def test_a_slave_lost_or_out_of_op_is_reported_at_the_first_bad_cycle(link, emulate, fault,
                                                                      match):
    emulate(REFERENCE, "--fault", fault)
    backend = _backend(link)
    backend.open()
    with pytest.raises(BackendError, match=match):
        _run(backend, [1.0] * 300)
    # detected at the first working-counter error, or at the next state check if the slaves'
    # AL states could not be read then (a loaded link): within a few cycles either way
    assert 1 <= backend.stats.wkc_errors <= 5
    backend.close()


_MASTER = """
import sys, time
from rig.backends.ethercat import EthercatBackend
from rig.bus_config import load_bus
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


def test_a_killed_master_leaves_the_dac_at_0_v_within_the_watchdog_time(link, emulate):
    emu = emulate()
    master = subprocess.Popen([sys.executable, "-c", _MASTER, str(REFERENCE), link[0]], cwd=ROOT,
                              stdout=subprocess.PIPE, text=True)
    try:
        line = master.stdout.readline()
        assert line.startswith("cycling"), line
        assert float(line.split()[1]) == pytest.approx(GAIN_N_PER_V * 5.0, abs=1e-3)
        master.send_signal(signal.SIGKILL)
    finally:
        master.kill()
        master.wait()
    watchdog = emu.wait_for("watchdog", timeout_s=5.0, slave=4)
    assert (watchdog["name"], watchdog["drive_v"]) == ("EL4132", 0.0)
    # the emulator polls with the watchdog deadline as timeout; 20 ms margin for the scheduler
    assert 0.1 <= watchdog["since_output_s"] <= 0.1 + 0.02
    assert "SAFE_OP+ERROR" in _states(emu.events(), 4)
