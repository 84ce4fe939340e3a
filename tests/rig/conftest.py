"""Fixtures shared by the tests over the emulated EtherCAT segment (root).

`link`: a veth pair (master end, emulator end) made for the test module, removed after it; skipped
with the reason where it cannot be made. `emulate(bus, *args)`: starts `python -m sim.ethercat` on
the emulator's end (extra command-line arguments: `--plant`, `--fault`, ...), waits for its `ready`
event and stops it (SIGTERM) after the test; it returns an `Emulator` with the JSON-lines events.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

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


REALTIME = ("--realtime", "50")
"""The emulator's default priority (SCHED_FIFO 50). The master keeps `receive_timeout_us` to the
microsecond (rig.backends.soem_socket): an emulator descheduled for longer than that loses the
frame, which on the loaded 2-core box happened to ~3 % of frames without it."""


class Emulator:
    """A `python -m sim.ethercat` subprocess and its JSON-lines events, at `REALTIME` unless the
    arguments give `--realtime`. OpenBLAS runs on one thread: its worker threads do not share the
    emulator's SCHED_FIFO priority, and a plant step waiting for a preempted worker took up to
    170 ms on the loaded 2-core box."""

    def __init__(self, interface: str, bus: Path, events: Path, *args: str) -> None:
        self.events_path = events
        if "--realtime" not in args:
            args = (*args, *REALTIME)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sim.ethercat", "--iface", interface, "--bus", str(bus),
             "--events", str(events), *args], cwd=ROOT, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        deadline = time.monotonic() + 20.0
        while not any(e["event"] == "ready" for e in self.events()):
            if self.proc.poll() is not None:
                raise RuntimeError(f"emulator exited: {self.proc.stderr.read()}")
            if time.monotonic() > deadline:
                raise RuntimeError("emulator not ready after 20 s")
            time.sleep(0.02)

    def events(self) -> list[dict]:
        if not self.events_path.exists():
            return []
        lines = self.events_path.read_text(encoding="utf-8").splitlines()
        return [json.loads(line) for line in lines if line.endswith("}")]

    def wait_for(self, event: str, timeout_s: float = 5.0, **fields: object) -> dict:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = [e for e in self.events() if e["event"] == event
                     and all(e.get(k) == v for k, v in fields.items())]
            if found:
                return found[0]
            time.sleep(0.005)
        raise AssertionError(f"no {event!r} event within {timeout_s} s: {self.events()}")

    def stop(self) -> list[dict]:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.events()


@pytest.fixture
def emulate(link, tmp_path):
    started: list[Emulator] = []

    def start(bus: Path = REFERENCE, *args: str) -> Emulator:
        emu = Emulator(link[1], bus, tmp_path / f"events{len(started)}.jsonl", *args)
        started.append(emu)
        return emu

    yield start
    for emu in started:
        emu.stop()
