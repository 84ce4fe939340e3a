"""Fixtures shared by the tests over the emulated EtherCAT segment (root).

`link`: a veth pair (master end, emulator end) made for the test module, removed after it; skipped
with the reason where it cannot be made. `emulate(bus, *args)`: starts `python -m sim.ethercat` on
the emulator's end (extra command-line arguments: `--plant`, `--fault`, ...; `REALTIME` unless they
give `--realtime`), waits for its `ready` event and stops it (SIGTERM) after the test; it returns a
`rig.emulated_bus.Emulator` with the JSON-lines events.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from rig.emulated_bus import Emulator
from sim.ethercat.link import LinkError, veth_down, veth_up

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "configs/rig/reference.yaml"


@pytest.fixture(scope="module")
def link():
    if os.geteuid() != 0:
        pytest.skip("a veth pair needs root")
    tag = os.getpid() % 100000
    master, emulator = f"ecm{tag}t", f"ecs{tag}t"
    try:
        veth_up(master, emulator)
    except LinkError as exc:
        pytest.skip(f"cannot make a veth pair: {exc}")
    yield master, emulator
    veth_down(master)


REALTIME = ("--realtime", "90")
"""The emulator's default priority (SCHED_FIFO 90, as `rig.emulator`'s default: above the loop's
80 and its sinks' 70). The master keeps `receive_timeout_us` to the microsecond, busy-polling
(rig.backends.soem_socket): an emulator descheduled for longer than that loses the frame, which
on the loaded 2-core box happened to ~3 % of frames without real-time priority, and to runs of
10 and more with the campaign's loop (80) and sinks (70) above an emulator at 50."""


@pytest.fixture
def emulate(link, tmp_path):
    started: list[Emulator] = []

    def start(bus: Path = REFERENCE, *args: str) -> Emulator:
        if "--realtime" not in args:
            args = (*args, *REALTIME)
        emu = Emulator(link[1], bus, *args, events=tmp_path / f"events{len(started)}.jsonl")
        started.append(emu)
        return emu

    yield start
    for emu in started:
        emu.stop()
