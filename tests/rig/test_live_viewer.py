"""`rig acquire` spawns a rerun viewer where one can be (a display, CI unset), and it receives the
run: tested on an Xvfb display, a rerun viewer process of ours is left open on acquire's port, its
window is mapped on the display, and while the run goes it holds a TCP connection on that port
that receives at least the run's signal values (`ss`: bytes_received). With no display, no viewer
is spawned and the run goes on.

Not a screenshot of the spawned window: under Xvfb with Mesa's lavapipe (Vulkan on the CPU) the
viewer renders (it uses CPU) but its window's pixels stay black (the swapchain's presentation does
not reach Xvfb), while `rerun FILE --screenshot-to`, which reads the frame back itself, works
(tests/rig/test_cli_view.py)."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from analysis.dataset import read_run
from rig.live.hub import HubOptions
from rig.live.wire import reachable

VIEWER_URL = f"rerun+http://127.0.0.1:{HubOptions().port}/proxy"  # rig acquire's viewer port
SCREEN = (1600, 1000)  # the Xvfb screen, pixels
pytestmark = pytest.mark.slow


@pytest.fixture
def one_run(sim_campaign) -> Path:
    """One run at 5 N, an 8 s chirp."""
    return sim_campaign("viewer", seed=4, duration_s=8, fade_in_s=2)


def viewer_connections() -> dict[int, int]:
    """Established TCP connections on acquire's viewer port, server side: pid -> bytes received
    (`ss -tinp`)."""
    port = HubOptions().port
    out = subprocess.run(["ss", "-Htinp", "state", "established", f"( sport = :{port} )"],
                         capture_output=True, text=True, check=True).stdout
    found: dict[int, int] = {}
    for pid, received in re.findall(r"pid=(\d+),.*?bytes_received:(\d+)", out, flags=re.S):
        found[int(pid)] = max(found.get(int(pid), 0), int(received))
    return found


def window_names(display: str) -> str:
    """The window tree of `display` (xwininfo, of x11-utils)."""
    return subprocess.run(["xwininfo", "-root", "-tree"], capture_output=True, text=True,
                          env=dict(os.environ, DISPLAY=display)).stdout


def ours(marker: str) -> list[int]:
    """Pids of the processes whose environment holds `marker` (the ones this test started)."""
    found = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if marker.encode() in (proc / "environ").read_bytes():
                    found.append(int(proc.name))
            except OSError:
                pass
    return found


def rerun_processes(marker: str) -> list[int]:
    """Our processes that are rerun (the viewer spawned by rig acquire)."""
    out = []
    for pid in ours(marker):
        try:
            if Path(f"/proc/{pid}/exe").resolve().name == "rerun":
                out.append(pid)
        except OSError:
            pass
    return out


def acquire(campaign: Path, tmp_path: Path, env: dict[str, str],
            pace: str = "--realtime") -> subprocess.Popen[str]:
    """`rig acquire --realtime` (or `pace`) of the campaign into tmp_path/out, started. In real
    time, as an operator watches the rig: the view streams every row (in virtual time its child
    drops what it cannot stream)."""
    return subprocess.Popen([sys.executable, "-m", "rig", "acquire", str(campaign), "--yes",
                             pace, "--out", str(tmp_path / "out")], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def child_env(marker: str, display: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("CI", "DISPLAY", "WAYLAND_DISPLAY", "PYTEST_XDIST_WORKER")}
    env |= {"RIG_TEST_MARKER": marker, "RERUN_ANALYTICS": "false"}
    if display is not None:
        env["DISPLAY"] = display
    return env


@pytest.fixture
def xvfb():
    """An Xvfb display of SCREEN (skips if it cannot be started)."""
    display = f":{900 + os.getpid() % 90}"
    server = subprocess.Popen(["Xvfb", display, "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24",
                               "-nolisten", "tcp"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 10
    while not Path(f"/tmp/.X11-unix/X{display[1:]}").exists():
        if server.poll() is not None or time.monotonic() > deadline:
            server.kill()
            pytest.skip(f"Xvfb {display} did not start")
        time.sleep(0.1)
    yield display
    server.terminate()
    server.wait(10)


@pytest.fixture
def viewer_port_free():
    if reachable(VIEWER_URL):
        pytest.skip(f"{VIEWER_URL} is taken (a viewer is open): rig acquire would reuse it")


@pytest.mark.skipif(shutil.which("Xvfb") is None,
                    reason="no Xvfb (apt-get install xvfb mesa-vulkan-drivers)")
@pytest.mark.skipif(shutil.which("ss") is None, reason="no ss (iproute2) to see the connection")
def test_acquire_spawns_a_viewer_on_a_display_and_it_receives_the_run(
        tmp_path: Path, one_run: Path, xvfb: str, viewer_port_free: None) -> None:
    marker = uuid.uuid4().hex
    received: dict[int, int] = {}
    try:
        proc = acquire(one_run, tmp_path, child_env(marker, xvfb))
        while proc.poll() is None:  # while it runs: the viewer's connections on its port
            for pid, n in viewer_connections().items():
                received[pid] = max(received.get(pid, 0), n)
            time.sleep(0.1)
        _, stderr = proc.communicate()
        assert proc.returncode == 0, stderr[-2000:]
        (viewer,) = rerun_processes(marker)  # left open after acquire, as documented
        args = Path(f"/proc/{viewer}/cmdline").read_bytes().split(b"\0")
        assert args[args.index(b"--port") + 1] == str(HubOptions().port).encode()
        assert reachable(VIEWER_URL), "the viewer listens on rig acquire's port"
        rows = len(read_run(tmp_path / "out/runs/safe/L1-5N/rep01.h5").samples)
        # drive, force, displacement, chirp frequency: a float64 value and an int64 time per row
        assert received.get(viewer, 0) > 4 * 16 * rows, received
        if shutil.which("xwininfo"):
            assert '"Rerun"' in window_names(xvfb), "the viewer's window is on the display"
    finally:
        for pid in rerun_processes(marker):
            os.kill(pid, signal.SIGTERM)


def test_acquire_without_a_display_spawns_no_viewer_and_runs(tmp_path: Path,
                                                             one_run: Path) -> None:
    marker = uuid.uuid4().hex
    try:
        # whether a viewer is spawned does not depend on the pace: in virtual time, to be quick
        proc = acquire(one_run, tmp_path, child_env(marker, None), "--virtual")
        _, stderr = proc.communicate(timeout=300)
        assert proc.returncode == 0, stderr[-2000:]
        assert rerun_processes(marker) == []
    finally:
        for pid in rerun_processes(marker):
            os.kill(pid, signal.SIGTERM)
    assert read_run(tmp_path / "out/runs/safe/L1-5N/rep01.h5").status == "complete"
