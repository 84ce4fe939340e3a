"""Campaigns over the emulated EtherCAT segment (root): `rig.campaign.run_campaign` with
`rig.backend: ethercat` against `python -m sim.ethercat` bound to the simulated pantograph.

The master opens the reference bus file with the functional-test timing (`bus_file`,
`conftest.FUNCTIONAL_TIMING`), so no frame is lost but those the faults lose, whatever the host's
load: the runs' counts are exact.

- The FRFs of paced runs over the bus (an emulator per run, started by `rig acquire`) agree with
  the same runs on the in-process backend (same plant, scenario and per-run seed) within the
  random error of the two H1 estimates, a response channel on an EL3102 input too.
- The bus's counts are in the run file's stop record (`bus_*`).
- Each injected fault gets its documented reaction (docs/ethercat.md): lost frames within limits:
  the run completes, ramps to 0 V and records the count; a cable pull or a slave in SAFE_OP: the run
  is aborted, the reason names the slave (and its AL status code), the DAC is at 0 V.

Fixtures `link` and `emulate`: tests/rig/conftest.py.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from analysis.dataset import read_run
from analysis.frf import frf_with_coherence
from rig.backends.emulated import EmulatorError
from rig.campaign import Selection, run_campaign, run_seed
from rig.config import load_campaign
from rig.manifest import PlannedRun
from sim.ethercat.link import link_kind, veth_down
from sim.schema.bus import load_bus
from sim.schema.configfile import ConfigError

# one worker runs every bus test, one after another (`--dist loadgroup`): two busy-polling
# masters and their SCHED_FIFO 90 emulators at once on 2 cores starve everything else
pytestmark = pytest.mark.xdist_group("bus")

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "configs/rig/reference.yaml"
PLANT = ROOT / "configs/plant/pantograph.yaml"
SEED = 3
RUN = PlannedRun("safe", 1, 7.0, 1)

CAMPAIGN = """\
name: bus
rig: {rig}
scenarios: {scenarios}
reference: safe
levels_n: [7]
friction_force_n: 15
chirp: {{f_start_hz: 0, f_stop_hz: 10, duration_s: {duration_s}, fade_in_s: 2, fade_out_s: 1}}
control: {{learning: {{enabled: false}}}}
limits: {{max_force_n: 60, max_displacement_m: 0.05, max_drive_v: 10,
          max_drive_slew_v_per_s: 2000}}
ramp_s: {ramp_s}
"""


SAFE_ONLY = "[{name: safe, damaged: false}]"


def _campaign(tmp_path: Path, rig: str, *, duration_s: float, ramp_s: float = 0.2,
              scenarios: str = SAFE_ONLY):
    path = tmp_path / f"campaign-{len(list(tmp_path.glob('campaign-*')))}.yaml"
    path.write_text(CAMPAIGN.format(rig=rig, duration_s=duration_s, ramp_s=ramp_s,
                                    scenarios=scenarios))
    return load_campaign(path)


def _acquire(campaign, out: Path, *, realtime: bool):
    """Run the campaign's one run; (summary, run file)."""
    summaries = run_campaign(campaign, out=out, selection=Selection(), resume=False,
                             realtime=realtime, confirm=lambda _: True, report=lambda _: None)
    assert len(summaries) == 1
    return summaries[0], read_run(out / "runs/safe/L1-7N/rep01.h5")


def _over_bus(tmp_path: Path, link, emulate, bus: Path, *faults: str, duration_s: float = 4.0):
    """The run over the emulated segment (the master on the bus file `bus`), the emulator bound
    to the pantograph with the run's seed; (summary, run file, the running emulator)."""
    fault_args = [a for f in faults for a in ("--fault", f)]
    emu = emulate(REFERENCE, "--plant", str(PLANT), "--scenario", RUN.scenario, "--seed",
                  str(run_seed(SEED, RUN)), *fault_args)
    campaign = _campaign(tmp_path, f"{{backend: ethercat, bus: {bus}, seed: {SEED}, "
                                   f"interface: {link[0]}}}", duration_s=duration_s)
    summary, run = _acquire(campaign, tmp_path / "bus", realtime=True)
    return summary, run, emu



def _frf(run, x: str, y: str):
    return frf_with_coherence(run.column(x), run.column(y), 1.0 / run.cycle_s, band_hz=BAND_HZ,
                              resolution_hz=RESOLUTION_HZ)


BAND_HZ, RESOLUTION_HZ, MIN_COHERENCE = (1.0, 7.0), 0.25, 0.9


def _assert_agrees_with_twin(bus, local) -> None:
    """The run over the bus has the FRF of its in-process twin (same plant, scenario, seed)."""
    # receptance X = displacement / force: both samples lag one cycle over the bus, X does not
    h_bus, h_sim = _frf(bus, "force_n", "displacement_m"), _frf(local, "force_n", "displacement_m")
    coherent = np.minimum(h_bus.coherence, h_sim.coherence) >= MIN_COHERENCE
    assert coherent.sum() >= 0.75 * len(coherent)
    rel = np.abs(h_bus.h - h_sim.h)[coherent] / np.abs(h_sim.h)[coherent]
    # "within noise": the random error of |H1| from n_d segments (Bendat & Piersol, Eq. 9.90),
    # eps = sqrt(1 - g2) / (|g| sqrt(2 n_d)); of the difference of two estimates, sqrt(2) eps;
    # 3 of those. The two runs share the plant's seed (the emulator's noise sequences are only
    # shifted by the bring-up frames), so they agree far closer: 0.2 % measured, 1 % asserted
    # (a calibration off by 1 % in either signal fails).
    g2 = np.minimum(h_bus.coherence, h_sim.coherence)[coherent]
    eps = np.sqrt((1 - g2) / (2 * h_bus.n_segments * g2))
    assert np.all(rel <= 3 * np.sqrt(2) * eps)
    assert rel.max() <= 0.01

    # drive -> force: over the bus the force comes back one cycle later, a phase of -2 pi f T
    d_bus, d_sim = _frf(bus, "drive_v", "force_n"), _frf(local, "drive_v", "force_n")
    omega = 2 * np.pi * d_bus.f_hz[coherent]
    phase = np.angle(d_bus.h / d_sim.h)[coherent]
    lag_cycles = -np.sum(omega * phase) / np.sum(omega**2) / bus.cycle_s
    assert lag_cycles == pytest.approx(1.0, abs=0.05)


@pytest.mark.slow
def test_a_paced_run_over_the_bus_counts_the_bus_and_ends_with_the_drive_at_0_v(
        tmp_path, link, emulate, bus_file):
    """A paced run on an emulator started by hand: its stop record has the bus's counts (none
    lost), its seed is not known to the master, and the emulator's last event is its stop at 0 V.
    (Its FRF against the in-process twin's: the emulator-per-run test below.)"""
    summary, bus, emu = _over_bus(tmp_path, link, emulate, bus_file())
    events = emu.stop()
    assert summary.status == "complete" and bus.end_status == "complete"
    assert bus.start["backend_kind"] == "ethercat" and bus.start["mode"] == "realtime"
    sim = _campaign(tmp_path, f"{{backend: sim, plant: {PLANT}, seed: {SEED}}}", duration_s=4.0)
    _, local = _acquire(sim, tmp_path / "sim", realtime=False)
    assert local.metadata["seed"] == run_seed(SEED, RUN)
    # the bus's counts in the stop record
    st = bus.stop
    assert st["bus_cycles"] >= st["cycles"]
    assert st["bad_cycles"] == st["bus_lost_frames"] == st["bus_wkc_errors"] == 0
    assert local.stop["bus_cycles"] == -1  # the in-process backend has no bus
    assert bus.metadata["seed"] == -1  # an emulator started by hand: its seed is not known here
    assert events[-1]["event"] == "stopped" and events[-1]["drive_v"] == 0.0


FAULT_AT = 1500  # process-data frames from the emulator's start: about 1.4 s into the run


@pytest.mark.parametrize("fault, status, reason", [
    (f"lose:at={FAULT_AT},count=5", "complete", ""),
    (f"lose:at={FAULT_AT},count=30", "aborted",
     r"^backend: 10 consecutive bad cycles \(max_bad_cycles = 10\); last: no frame returned$"),
    (f"pull:slave=3,at={FAULT_AT}", "aborted",
     r"^backend fault: .*working counter 3, expected 8: slave 3 \(EL5101\) does not answer "
     r"\(cable pulled or slave lost\); slave 4 \(EL4132\) does not answer"),
    (f"status:slave=2,byte=0,bit=3,at={FAULT_AT},count=30", "aborted",
     r"^backend: 10 consecutive bad cycles \(max_bad_cycles = 10\); last: slave 2 \(EL3356-0010\) "
     r"status: data invalid$"),
    (f"safeop:slave=4,at={FAULT_AT},code=0x1A", "aborted",
     r"^backend fault: .*working counter 6, expected 8: slave 4 \(EL4132\) left OP: "
     r"SAFE_OP\+ERROR, AL status code 0x001A"),
])
def test_each_injected_fault_gets_its_documented_reaction(tmp_path, link, emulate, bus_file,
                                                          fault, status, reason):
    bus = bus_file()
    summary, run, emu = _over_bus(tmp_path, link, emulate, bus, fault)
    assert run.stop["status"] == status and re.search(reason, run.stop["reason"]), run.stop
    assert summary.status == run.end_status
    st = run.stop
    drive = run.column("drive_v")
    if fault.startswith("lose"):
        lost = int(fault.split("count=")[1])
        # the loop's limit (10 in a row) starts the ramp; the ramp's first exchange loses the
        # 11th frame, and the bus raises (its own limit) before that cycle is recorded
        assert (st["bus_lost_frames"], st["bad_cycles"]) == ((5, 5) if lost == 5 else (11, 10))
    if status == "complete":  # the run ramps down to 0 V over ramp_s and completes
        assert st["ramp_start_cycle"] >= 0 and drive[-1] == 0.0
        assert len(drive) - st["ramp_start_cycle"] == round(0.2 / run.cycle_s)
        assert st["max_consecutive_bad_cycles"] == 5
    else:  # the backend failed: no further exchange; close (or the watchdog) sets 0 V
        assert st["rows"] == st["cycles"] > FAULT_AT - 200
    if fault.startswith("pull"):  # nothing reaches the DAC beyond the pull: its watchdog
        watchdog = emu.wait_for("watchdog", timeout_s=10.0, slave=4)
        assert watchdog["drive_v"] == 0.0
        assert watchdog["since_output_s"] >= load_bus(bus).watchdog_ms * 1e-3
    events = emu.stop()
    if fault.startswith("safeop"):  # out of OP, the DAC puts out its safe state at once
        assert any(e["event"] == "state" and e["slave"] == 4 and e["new"] == "SAFE_OP+ERROR"
                   for e in events)
    assert events[-1]["event"] == "stopped" and events[-1]["drive_v"] == 0.0


def test_the_demo_campaign_header_gives_each_runs_seed():
    campaign = load_campaign(ROOT / "configs/demo-ethercat.yaml")
    rig = campaign.spec.rig
    assert (rig.backend, rig.interface, rig.emulator.interface) == ("ethercat", None, "ecs0")
    runs = [PlannedRun(s.name, 1, q, 1) for s in campaign.spec.scenarios
            for q in campaign.spec.levels_n]
    assert len(runs) == 2
    for run in runs:
        assert f"{run.run_id} {run_seed(rig.seed, run)}" in campaign.text


# -- rig acquire starts the emulator (rig.emulator) ----------------------------------------------
ALT = ROOT / "configs/rig/alt.yaml"
TIP_INPUT = """  inputs:
    tip:                   # EL3102 channel 2: an accelerometer's conditioner, 1 V per m/s^2
      slave: EL3102
      object: "0x6010:11"
      type: s16
      scale: 3.0518509475997192e-4   # 1 (m/s^2)/V x 10 V / 32767
      unit: m/s^2
  drive:"""
TABLE = """channels:
  - {{name: force, quantity: force, unit: N, node: pan-head, input: load_cell, reference: true}}
  - {{name: head, quantity: displacement, unit: m, node: pan-head, input: encoder}}
  - {{name: tip, quantity: acceleration, unit: m/s^2, node: bar-vertical, input: {tip},
     sensor: {{make: PCB, model: 352C33, serial: LW260119}}}}
"""


TWO_SCENARIOS = "[{name: safe, damaged: false}, {name: bolt-removed, damaged: true}]"


def _emulated_rig(master: str, emulator: str, bus: Path) -> str:
    return (f"{{backend: ethercat, bus: {bus}, seed: {SEED}, interface: {master}, "
            f"emulator: {{plant: {PLANT}, interface: {emulator}, realtime_priority: 90}}}}")


def _our_emulators(interface: str) -> list[str]:
    """Command lines of running emulators serving `interface` (/proc, no signal sent)."""
    out = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"sim.ethercat" in cmd and interface.encode() in cmd:
            out.append(b" ".join(cmd).decode())
    return out


@pytest.mark.slow
def test_rig_acquire_starts_the_emulator_per_run_with_its_seed_and_removes_what_it_made(
        tmp_path, link, bus_file):
    """Two scenarios on the alt bus with the bar tip's accelerometer on the EL3102's second input:
    `rig acquire` starts an emulator per run (the run's scenario, seed and `--channels`) and
    removes the pair it made; each run has the FRFs of its in-process twin, the tip's to the force
    too (within 1 % where both are coherent)."""
    # `link` only shows a veth pair can be made here; rig acquire makes its own pair
    tag = os.getpid() % 100000
    master, emulator = f"ecm{tag}a", f"ecs{tag}a"
    assert link_kind(master) is None and link_kind(emulator) is None
    bus = _campaign(tmp_path, _emulated_rig(master, emulator, bus_file(ALT, **{"  drive:":
                                                                                 TIP_INPUT})),
                    duration_s=DURATION_S, scenarios=TWO_SCENARIOS)
    bus.path.write_text(bus.path.read_text() + TABLE.format(tip="tip"))
    # no --realtime: an EtherCAT campaign is paced by default
    res = subprocess.run([sys.executable, "-m", "rig", "acquire", str(bus.path), "--yes",
                          "--no-view", "--out", str(tmp_path / "bus")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 run(s), 2 complete, 0 aborted" in res.stdout
    assert link_kind(master) is None and link_kind(emulator) is None  # the pair it made is gone
    assert _our_emulators(emulator) == []
    sim = _campaign(tmp_path, f"{{backend: sim, plant: {PLANT}, seed: {SEED}}}",
                    duration_s=DURATION_S, scenarios=TWO_SCENARIOS)
    sim.path.write_text(sim.path.read_text() + TABLE.format(tip="model"))
    run_campaign(load_campaign(sim.path), out=tmp_path / "sim", selection=Selection(),
                 resume=False, realtime=False, confirm=lambda _: True, report=lambda _: None)
    for scenario in ("safe", "bolt-removed"):
        over_bus = read_run(tmp_path / f"bus/runs/{scenario}/L1-7N/rep01.h5")
        twin = read_run(tmp_path / f"sim/runs/{scenario}/L1-7N/rep01.h5")
        seed = run_seed(SEED, PlannedRun(scenario, 1, 7.0, 1))
        assert over_bus.end_status == "complete" and over_bus.start["backend_kind"] == "ethercat"
        assert over_bus.start["mode"] == "realtime" and twin.start["mode"] == "virtual"
        assert over_bus.metadata["seed"] == twin.metadata["seed"] == seed
        with h5py.File(tmp_path / f"bus/runs/{scenario}/L1-7N/rep01.h5") as f:
            emulator_args = f["start/backend_details"].attrs["emulator"]
        assert f"--scenario {scenario} --seed {seed} " in emulator_args
        assert "--channels" in emulator_args
        st = over_bus.stop
        assert st["bad_cycles"] == 0, {k: v for k, v in st.items() if k.startswith(("bus_", "bad"))}
        _assert_agrees_with_twin(over_bus, twin)
    # the tip of the loose bar (its own motion; the bolted bar moves with the pan head)
    run = "runs/bolt-removed/L1-7N/rep01.h5"
    over_bus, twin = read_run(tmp_path / "bus" / run), read_run(tmp_path / "sim" / run)
    h_bus, h_sim = _frf(over_bus, "force_n", "ch_tip"), _frf(twin, "force_n", "ch_tip")
    coherent = np.minimum(h_bus.coherence, h_sim.coherence) >= MIN_COHERENCE
    assert coherent.sum() >= 0.5 * len(coherent)
    rel = np.abs(h_bus.h - h_sim.h)[coherent] / np.abs(h_sim.h)[coherent]
    assert rel.max() <= 0.01, rel.max()
    assert np.max(np.abs(over_bus.column("ch_tip"))) > 1.0  # the bar's own motion, m/s^2


def _started(tmp_path: Path, master: str, emulator: str, bus: Path) -> subprocess.Popen:
    """`rig acquire` of a two-scenario emulated campaign of 30 s runs, once its first run's
    emulator serves and the run has begun."""
    tmp_path.mkdir()
    campaign = _campaign(tmp_path, _emulated_rig(master, emulator, bus), duration_s=30.0,
                         scenarios=TWO_SCENARIOS)
    rig = subprocess.Popen([sys.executable, "-m", "rig", "acquire", str(campaign.path), "--yes",
                            "--realtime", "--no-view", "--out", str(tmp_path / "out")], cwd=ROOT,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    run_file = tmp_path / "out/runs/safe/L1-7N/rep01.h5"
    deadline = time.monotonic() + 60.0
    while not (_our_emulators(emulator) and run_file.exists()):
        assert rig.poll() is None and time.monotonic() < deadline, rig.communicate()[0]
        time.sleep(0.05)
    time.sleep(1.0)  # the run cycles
    return rig


@pytest.mark.slow
def test_ctrl_c_or_a_killed_rig_acquire_leaves_no_emulator(tmp_path, link, bus_file):
    tag = os.getpid() % 100000
    master, emulator = f"ecm{tag}c", f"ecs{tag}c"
    bus = bus_file()
    rig = _started(tmp_path / "int", master, emulator, bus)
    rig.send_signal(signal.SIGINT)   # Ctrl-C: the run ramps down, no other run starts
    out = rig.communicate(timeout=60)[0]
    assert rig.returncode == 130, out
    run = read_run(tmp_path / "int/out/runs/safe/L1-7N/rep01.h5")
    assert run.end_status.startswith("aborted") and "interrupt" in run.stop["reason"]
    assert _our_emulators(emulator) == []
    assert link_kind(master) is None and link_kind(emulator) is None

    rig = _started(tmp_path / "kill", master, emulator, bus)
    (cmd,) = _our_emulators(emulator)
    rig.kill()                       # SIGKILL: nothing runs in rig acquire any more
    rig.wait()
    try:
        deadline = time.monotonic() + 10.0
        while _our_emulators(emulator) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _our_emulators(emulator) == []  # its death signal stopped it
    finally:  # left behind (documented): the pair and the emulator's temporary folder
        veth_down(master)
        events = Path(cmd.split("--events ")[1].split()[0])
        shutil.rmtree(events.parent)


DURATION_S = 20.0  # per run: 23 s with the fades; 24 of the 25 bins coherent in both scenarios


def test_an_emulator_with_the_sim_backend_is_refused_naming_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"rig\.emulator: .*only the ethercat backend has an "
                                          r"emulator"):
        _campaign(tmp_path, f"{{backend: sim, plant: {PLANT}, emulator: {{plant: {PLANT}}}}}",
                  duration_s=4.0)


def _acquire_refused(campaign, out: Path, match: str) -> None:
    with pytest.raises(EmulatorError, match=match):
        run_campaign(campaign, out=out, selection=Selection(), resume=False, realtime=True,
                     confirm=lambda _: True, report=lambda _: None)
    assert not out.exists()  # refused before anything started


def test_an_emulated_campaign_without_root_is_refused_before_anything_starts(tmp_path,
                                                                            monkeypatch):
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    campaign = _campaign(tmp_path, _emulated_rig("ecmx0", "ecsx0", REFERENCE), duration_s=4.0)
    _acquire_refused(campaign, tmp_path / "out", r"rig\.emulator: the emulated segment needs "
                                                 r"root .*running as uid 1000")
    assert link_kind("ecmx0") is None


def test_an_emulator_interface_that_cannot_be_a_veth_end_is_refused(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("the check after the root check needs root")
    campaign = _campaign(tmp_path, _emulated_rig(f"ecm{os.getpid() % 100000}r", "lo", REFERENCE),
                         duration_s=4.0)
    _acquire_refused(campaign, tmp_path / "out", r"rig\.emulator\.interface: cannot bring up "
                                                 r"the veth pair .* <-> lo .*expected absent or "
                                                 r"a veth pair")
    assert link_kind(f"ecm{os.getpid() % 100000}r") is None


def test_an_emulated_campaign_on_a_pair_already_served_is_refused(tmp_path, link, emulate):
    emulate()  # an emulator started by hand on the pair
    campaign = _campaign(tmp_path, _emulated_rig(*link, REFERENCE), duration_s=4.0)
    _acquire_refused(campaign, tmp_path / "out", r"rig\.emulator\.interface: expected no "
                                                 r"EtherCAT socket on the veth pair, found "
                                                 rf"\{{'{link[0]}': 0, '{link[1]}': 1\}}")
    assert link_kind(link[0]) == ("veth", link[1])  # a pair it did not make is left




def test_a_channel_on_an_input_the_bus_file_lacks_is_refused(tmp_path, bus_file):
    bus = bus_file(ALT)
    campaign = _campaign(tmp_path, f"{{backend: ethercat, bus: {bus}, seed: {SEED}}}",
                         duration_s=4.0)
    campaign.path.write_text(campaign.path.read_text() + TABLE.format(tip="accel"))
    with pytest.raises(ConfigError, match=r"channels\[2\]\.input: expected load_cell, encoder or "
                                          r"an input of the bus file .*\(it has none\)"):
        load_campaign(campaign.path)
