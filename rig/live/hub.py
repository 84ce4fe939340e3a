"""The live view's hub: the rerun process(es) every run streams to, started by `rig acquire` and
`rig view` (docs/live-view.md).

- `rrd` and/or `serve`: one `rerun` server on `bind:port`, `--save FILE` writing the recording to
  an .rrd file as it comes, `--serve-grpc` keeping the last `server_memory_limit` of it for viewers
  that connect (`rerun rerun+http://HOST:PORT/proxy`); `--view` adds a viewer connected to it.
- `view` alone: the viewer is the hub (it listens on `port`; a viewer already there is reused).
- `bind` is checked by `rig.live.address`: rig connects only to this host (loopback for
  `0.0.0.0`/`::`), and says on stderr, once, when the hub it starts is reachable from other hosts.

A hub runs in its own process, so its memory is bounded by its limits, whoever connects or not.
`close()` stops the server (SIGTERM), gives the .rrd file rerun's footer (`rerun rrd migrate`) and
leaves the viewer open. Not SIGINT: rerun's server has a handler for neither (both end it at once,
what it received is on disk before, see `_wait_until_settled`), and a command started as a
background job of a non-interactive shell (`rig acquire ... &` in a script) ignores SIGINT, and so
do its children: the server went on until the stop's timeout and was killed.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import rerun_cli

from rig.live.address import bind_address
from rig.live.view import LiveViewFactory
from rig.live.wire import LiveTarget, reachable

__all__ = ["HubError", "HubOptions", "LiveHub", "add_rrd_footer", "can_spawn_viewer", "free_port",
           "live_factory", "rerun_binary"]

START_TIMEOUT_S = 15.0
STOP_TIMEOUT_S = 10.0


class HubError(ValueError):
    """A hub option is invalid or its rerun process did not start; the message says which."""


@dataclass(frozen=True)
class HubOptions:
    """What `rig acquire`'s --view, --rrd, --serve and --bind ask for."""

    view: bool = False
    rrd: Path | None = None
    serve: bool = False
    bind: str = "127.0.0.1"
    port: int = 9876
    memory_limit: str = "25%"          # the viewer's
    server_memory_limit: str = "1GiB"  # what the server keeps for late viewers (--serve)

    @property
    def wanted(self) -> bool:
        """Anything to stream to at all (else the runs get no live view)."""
        return self.view or self.serve or self.rrd is not None


def rerun_binary() -> str:
    """The rerun executable shipped with rerun-sdk."""
    return os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")


def can_spawn_viewer() -> bool:
    """A display to open a viewer on, and not in CI."""
    if os.environ.get("CI"):
        return False
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on `host` right now."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class LiveHub:
    """Starts the hub for `options`; `start(recording_id)` gives the runs' `LiveTarget`."""

    def __init__(self, options: HubOptions) -> None:
        if not 0 < options.port < 65536:
            raise HubError(f"port: expected 1..65535, got {options.port}")
        if options.rrd is not None and options.rrd.exists():
            raise HubError(f"--rrd: expected a new file, got existing {options.rrd}")
        self.address = bind_address(options.bind)  # BindError: not this host's
        self.options = options
        self.server: subprocess.Popen[bytes] | None = None
        self.viewer: subprocess.Popen[bytes] | None = None
        self.url = ""

    def start(self, recording_id: str) -> LiveTarget | None:
        """Start what the options ask for; None if they ask for nothing."""
        o = self.options
        if not o.wanted:
            return None
        self.url = self.address.url(o.port)
        if o.serve or o.rrd is not None:
            args = [rerun_binary(), "--bind", o.bind, "--port", str(o.port),
                    "--server-memory-limit", o.server_memory_limit if o.serve else "0B"]
            if o.serve:
                args.append("--serve-grpc")
            if o.rrd is not None:
                o.rrd.parent.mkdir(parents=True, exist_ok=True)
                args += ["--save", str(o.rrd)]
            if reachable(self.url):
                raise HubError(f"--port: expected a free port, {o.port} is in use on "
                               f"{self.address.probe}")
            self._warn_if_exposed()
            self.server = self._spawn(args, detach=False)
            self._wait_listening("rerun server")
            if o.view:
                self.viewer = self._spawn([rerun_binary(), "--connect", self.url,
                                           "--memory-limit", o.memory_limit], detach=True)
        elif not reachable(self.url):  # view alone: a viewer already listening is reused
            self._warn_if_exposed()
            self.viewer = self._spawn([rerun_binary(), "--port", str(o.port), "--bind", o.bind,
                                       "--memory-limit", o.memory_limit, "--expect-data-soon"],
                                      detach=True)
            self._wait_listening("rerun viewer")
        return LiveTarget(self.url, recording_id)

    def close(self) -> None:
        """Stop the server (the .rrd file is complete once this returns); the viewer stays.
        A footer that could not be added is said on stderr: the recording is all there anyway."""
        server, self.server = self.server, None
        if server is None or server.poll() is not None:
            return
        if self.options.rrd is not None:
            _wait_until_settled(self.options.rrd)
        server.terminate()
        try:
            server.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
        problem = add_rrd_footer(self.options.rrd) if self.options.rrd is not None else ""
        if problem:
            print(f"warning: {problem}", file=sys.stderr)

    def __enter__(self) -> LiveHub:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _warn_if_exposed(self) -> None:
        """Say on stderr that the hub about to start can be reached from other hosts."""
        warning = self.address.warning(self.options.port)
        if warning:
            print(warning, file=sys.stderr)

    @staticmethod
    def _spawn(args: list[str], *, detach: bool) -> subprocess.Popen[bytes]:
        """Start a rerun process quietly (no analytics prompt); `detach`: it outlives us."""
        env = dict(os.environ, RERUN_ANALYTICS="false")
        return subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=env, start_new_session=detach)

    def _wait_listening(self, what: str) -> None:
        """Wait until the hub accepts connections; stop it and raise if it does not."""
        process = self.server or self.viewer
        assert process is not None
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if reachable(self.url):
                return
            if process.poll() is not None:
                raise HubError(f"{what}: exited with code {process.returncode} before listening "
                               f"on {self.url} (port taken? bind address valid?)")
            time.sleep(0.05)
        process.kill()
        raise HubError(f"{what}: expected to listen on {self.url} within {START_TIMEOUT_S} s")


def add_rrd_footer(path: Path) -> str:
    """Rewrite the .rrd file that `rerun --save` wrote with rerun's footer (the manifest of its
    chunks): the server streams messages to the file and stops without one, so rerun's reader
    warns and falls back to a scan of the whole file.

    `rerun rrd migrate` writes the footer (`rrd route` writes an empty one). It renames its input
    to NAME.backup.rrd and writes a new file, so it is run on a second hard link to the file: the
    file itself is never opened for writing, and is replaced only by a complete rewrite that reads
    back with a recording in it. On any failure the file stays as it was and the reason is
    returned ("" on success)."""
    if not path.exists():
        return ""
    work = path.with_name(f".{path.stem}.footer.rrd")
    backup = path.with_name(f".{path.stem}.footer.backup.rrd")
    for stale in (work, backup):
        stale.unlink(missing_ok=True)
    try:
        os.link(path, work)
        done = subprocess.run([rerun_binary(), "rrd", "migrate", str(work)],
                              stdin=subprocess.DEVNULL, capture_output=True, text=True,
                              timeout=STOP_TIMEOUT_S + path.stat().st_size / 20e6,
                              env=dict(os.environ, RERUN_ANALYTICS="false"))
        if done.returncode != 0 or not backup.exists():
            said = (done.stderr.strip() or done.stdout.strip()).splitlines()
            why = said[-1] if said else f"exit code {done.returncode}"
            return f"{path}: left without a footer (rerun rrd migrate: {why})"
        if not _has_recording(work):
            return f"{path}: left without a footer (the rewrite holds no recording)"
        os.replace(work, path)
        return ""
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"{path}: left without a footer ({exc})"
    finally:
        for temporary in (work, backup):
            temporary.unlink(missing_ok=True)


def _has_recording(path: Path) -> bool:
    """`path` has a footer whose manifest lists a recording (what `RrdReader.store()` needs)."""
    from rerun.chunk import RrdReader  # rerun's reader: only here, at the end of a command

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "no footer" is a RerunWarning: not a recording here
        try:
            return bool(RrdReader(path).recordings())
        except (Warning, ValueError, OSError):
            return False


def _wait_until_settled(path: Path, quiet_s: float = 0.5, timeout_s: float = STOP_TIMEOUT_S
                        ) -> None:
    """Wait until the server has written what it received: `path` has not grown for `quiet_s`
    (at most `timeout_s`). A stream's flush only says the server has the data; stopping the server
    at once could leave the last messages of the last run out of the .rrd file."""
    deadline = time.monotonic() + timeout_s
    size, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        now = path.stat().st_size if path.exists() else 0
        if now != size:
            size, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return
        time.sleep(0.05)


@contextmanager
def live_factory(options: HubOptions, campaign_name: str,
                 sweep_s: float) -> Iterator[LiveViewFactory | None]:
    """For `rig acquire`: the hub of `options` while the campaign runs, and the sink factory
    for `run_campaign(..., sinks=...)` (None if nothing is asked for). One recording per call."""
    with LiveHub(options) as hub:
        target = hub.start(f"{campaign_name}:{time.strftime('%Y%m%dT%H%M%S')}")
        yield None if target is None else LiveViewFactory(target, sweep_s)
