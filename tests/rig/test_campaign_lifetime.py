"""`rig acquire` as a process: stop signals, its worker processes' end, one writer per folder.

Each test starts `rig acquire` on a small simulated campaign and acts once a run is under way (its
file exists and says it is running), never after a guessed sleep.
"""

import contextlib
import fcntl
import os
import select
import signal
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from analysis.dataset import RunFileError, read_run, read_status
from rig.campaign import _ready
from rig.loop.signals import StopSignals

_WAIT_S = 120.0   # for a start-up or a run's end on a loaded machine: generous, never reached


def _acquire(path: Path, out: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "rig", "acquire", str(path), "--out", str(out),
                             "--yes", "--no-view", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _running(proc: subprocess.Popen[str], out: Path, n: int) -> list[Path]:
    """Wait for `n` run files that say their run is going; return them."""
    deadline = time.monotonic() + _WAIT_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        found = []
        for p in sorted(out.glob("runs/*/*/*.h5")):
            try:
                if read_status(p) == "incomplete":
                    found.append(p)
            except (RunFileError, OSError, KeyError):
                pass    # being created
        if len(found) >= n:
            return found
        time.sleep(0.05)
    raise AssertionError(f"no {n} running run(s) in {out} after {_WAIT_S} s")


def _children(pid: int) -> list[int]:
    """The processes whose parent is `pid` (its workers, multiprocessing's resource tracker)."""
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _ended(pid: int) -> bool:
    """The process is gone, or a zombie (it has exited; only its parent's wait is missing)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


@pytest.fixture
def reaped() -> Iterator[list[int]]:
    """Processes a test leaves behind when it fails (today's orphaned workers): killed after."""
    pids: list[int] = []
    yield pids
    for pid in pids:
        if not _ended(pid):
            os.kill(pid, signal.SIGKILL)


@pytest.fixture
def four_groups(sim_campaign):
    """Two scenarios x two levels x two repetitions, 400 s chirps (several seconds each in
    virtual time): four groups for two worker processes."""
    return sim_campaign("four", seed=4, scenarios=("safe", "bolt-removed"), levels_n=(5, 7),
                        repetitions=2, duration_s=400)


def _assert_stopped(files: list[Path], cause: str, out: Path) -> None:
    """Each run ramped its drive down and says why; no further run started."""
    for f in files:
        run = read_run(f)
        assert run.status == "aborted" and run.stop["cause"] == cause, (f, run.end_status)
        assert run.reason.startswith({"terminated": "terminated (SIG",
                                      "interrupted": "interrupted"}[cause])
        drive = run.column("drive_v")
        assert drive[-1] == 0.0 and run.stop["ramp_start_cycle"] >= 0
    assert sorted(out.glob("runs/*/*/*.h5")) == sorted(files)


@pytest.mark.parametrize("signum, code, args, cause", [
    (signal.SIGTERM, 143, ("--realtime",), "terminated"),       # paced, in this process
    (signal.SIGHUP, 129, ("--workers", "1"), "terminated"),     # virtual time, in this process
                                                                # (a terminal's end: below)
    (signal.SIGINT, 130, ("--workers", "2"), "interrupted"),    # `kill -INT PID`: the workers'
])                                                              # runs stop too
def test_a_stop_signal_stops_every_run_in_order(tmp_path: Path, four_groups, signum: int,
                                                code: int, args: tuple[str, ...],
                                                cause: str) -> None:
    out = tmp_path / "out"
    n = 2 if "2" in args else 1
    proc = _acquire(four_groups, out, *args)
    files = _running(proc, out, n)
    proc.send_signal(signum)   # to the campaign's process alone, not to its workers
    stdout, stderr = proc.communicate(timeout=_WAIT_S)
    assert proc.returncode == code, stderr                # never 0 with runs not done
    _assert_stopped(files, cause, out)
    assert f"{n} run(s), 0 complete, {n} aborted" in stdout            # the summary
    assert f"8 of 8 run(s) not complete (stopped by {signal.Signals(signum).name})" in stderr
    assert "--resume" in stderr and "Traceback" not in stderr


def test_the_end_of_its_terminal_stops_the_campaign_in_order(tmp_path: Path,
                                                             four_groups) -> None:
    # the terminal closes: SIGHUP, and every later write to it fails (EIO)
    out = tmp_path / "out"
    master, slave = os.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "rig", "acquire", str(four_groups), "--out",
                             str(out), "--yes", "--no-view", "--workers", "2"],
                            stdin=slave, stdout=slave, stderr=slave, start_new_session=True,
                            preexec_fn=lambda: fcntl.ioctl(0, termios.TIOCSCTTY, 0))
    os.close(slave)
    shown = bytearray()
    reading = threading.Event()
    reading.set()

    def read() -> None:   # what the terminal shows, so that no write of it waits
        while reading.is_set():
            if select.select([master], [], [], 0.05)[0]:
                with contextlib.suppress(OSError):
                    shown.extend(os.read(master, 65536))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    files = _running(proc, out, 2)
    reading.clear()
    reader.join()
    os.close(master)   # the terminal's end
    assert proc.wait(timeout=_WAIT_S) == 129, shown.decode(errors="replace")
    _assert_stopped(files, "terminated", out)
    assert all(read_run(f).reason == "terminated (SIGHUP)" for f in files)


def test_sigkill_of_the_campaign_process_ends_its_workers(tmp_path: Path, four_groups,
                                                          reaped: list[int]) -> None:
    out = tmp_path / "out"
    proc = _acquire(four_groups, out, "--workers", "2")
    files = _running(proc, out, 2)
    kids = _children(proc.pid)
    reaped.extend(kids)
    workers = [pid for pid in kids if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()]
    assert len(workers) == 2
    os.kill(workers[0], signal.SIGSTOP)   # a worker that cannot end yet keeps the folder locked
    proc.kill()
    proc.wait(timeout=_WAIT_S)   # not its pipes' end: a surviving worker holds them open
    second = subprocess.run([sys.executable, "-m", "rig", "acquire", str(four_groups), "--out",
                             str(out), "--yes", "--no-view", "--resume"],
                            capture_output=True, text=True, timeout=_WAIT_S)
    assert second.returncode == 2 and f"in use by another rig acquire (PID {proc.pid} " in \
        second.stderr, second.stderr
    os.kill(workers[0], signal.SIGCONT)
    deadline = time.monotonic() + 60.0
    while not all(_ended(pid) for pid in kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert [pid for pid in kids if not _ended(pid)] == []
    proc.communicate(timeout=_WAIT_S)
    _assert_stopped(files, "terminated", out)   # their runs ramped down; no other run started
    with (out / "acquire.lock").open("r+") as lock:   # the kernel has freed the folder
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)


def test_a_worker_that_dies_ends_the_campaign_in_order_and_resume_completes_it(
        tmp_path: Path, sim_campaign, reaped: list[int]) -> None:
    """A worker process killed mid-run (as a crash in HDF5 would end it): the pool ends every
    worker; `rig acquire` names the runs that were going, prints the summary, exits 3 with the
    --resume hint, no traceback; `--resume` sets the unfinished files aside and completes them."""
    out = tmp_path / "out"
    campaign = sim_campaign("four", seed=4, scenarios=("safe", "bolt-removed"), levels_n=(5, 7),
                            repetitions=2, duration_s=100)  # the groups of `four_groups`, shorter
    proc = _acquire(campaign, out, "--workers", "2")
    _running(proc, out, 2)
    kids = _children(proc.pid)
    reaped.extend(kids)
    workers = [pid for pid in kids if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()]
    os.kill(workers[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=_WAIT_S)
    assert proc.returncode == 3, stdout + stderr
    assert "aborted: its worker process" in stdout and "Traceback" not in stderr  # the table
    assert ": aborted: its worker process died (killed by a signal" in stderr  # the run, named
    assert "of 8 run(s) not complete; continue with the same command and --resume" in stderr
    going = [p for p in out.glob("runs/*/*/*.h5") if read_status(p) != "complete"]
    assert going and all(p.parts[-3] == "safe" for p in going)  # the first groups: safe's
    again = subprocess.run([sys.executable, "-m", "rig", "acquire", str(campaign), "--out",
                            str(out), "--yes", "--no-view", "--resume", "--scenario", "safe"],
                           capture_output=True, text=True, timeout=4 * _WAIT_S)
    assert again.returncode == 0, again.stdout + again.stderr
    runs = sorted(out.glob("runs/safe/*/*.h5"))
    assert len(runs) == 4 and all(read_status(r) == "complete" for r in runs)
    assert len(list(out.glob("aside/*.h5"))) == len(going), "set aside, never deleted"


def test_a_second_writer_is_refused_and_readers_still_read(tmp_path: Path, four_groups) -> None:
    out = tmp_path / "out"
    first = _acquire(four_groups, out, "--realtime")
    (live,) = _running(first, out, 1)
    second = subprocess.run([sys.executable, "-m", "rig", "acquire", str(four_groups), "--out",
                             str(out), "--yes", "--no-view", "--resume"],
                            capture_output=True, text=True, timeout=_WAIT_S)
    assert second.returncode == 2, second.stderr
    assert f"in use by another rig acquire (PID {first.pid} on " in second.stderr
    assert ", since 20" in second.stderr and "Traceback" not in second.stderr
    assert read_status(live) == "incomplete" and not (out / "aside").exists()  # left alone
    reader = subprocess.run([sys.executable, "-m", "rig", "analyze", str(out)],
                            capture_output=True, text=True, timeout=_WAIT_S)
    assert "in use" not in reader.stderr and "(run safe/L1-5N/rep01): incomplete" in reader.stderr
    first.send_signal(signal.SIGINT)
    _, stderr = first.communicate(timeout=_WAIT_S)
    assert first.returncode == 130, stderr
    assert read_status(live) == "aborted: interrupted (Ctrl-C)"


def test_a_stop_signal_while_the_operator_is_asked_answers_no_at_once() -> None:
    # real hardware asks before each scenario; a signal then must not wait for the answer
    assert threading.current_thread() is threading.main_thread()   # signals reach this thread
    before = signal.getsignal(signal.SIGTERM)

    def confirm(instruction: str) -> bool:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(_WAIT_S)   # the operator is thinking
        return True

    stop = StopSignals()
    assert _ready(confirm, "Set the structure up.", stop) is False
    assert stop.signum == signal.SIGTERM and signal.getsignal(signal.SIGTERM) is before
