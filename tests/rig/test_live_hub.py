"""The live view's hub ends its rerun server on `close()` however `rig` was started: a background
job of a non-interactive shell (`rig acquire ... &` in a script) ignores SIGINT, and its children
inherit that (POSIX, exec keeps ignored signals)."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
import rerun as rr

from rig.live.hub import HubOptions, LiveHub, free_port
from rig.testing.rrd import read_rrd


@pytest.fixture
def sigint_ignored():
    """This process ignores SIGINT (as a background job's does) while the test runs."""
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


def test_the_server_ends_on_close_when_sigint_is_ignored(tmp_path: Path,
                                                         sigint_ignored: None) -> None:
    """Ended by the stop signal itself (SIGTERM), not killed after the stop's timeout, and the
    .rrd file holds every value sent."""
    rrd = tmp_path / "run.rrd"
    hub = LiveHub(HubOptions(rrd=rrd, port=free_port()))
    target = hub.start("ignored")
    assert target is not None
    server = hub.server
    assert server is not None
    stream = rr.RecordingStream("rig-test", recording_id="ignored")
    stream.connect_grpc(target.url)
    for i in range(100):
        stream.set_time("cycle", sequence=i)
        stream.log("value", rr.Scalars(float(i)))
    stream.flush(timeout_sec=30)
    stream.disconnect()
    hub.close()
    assert server.returncode == -signal.SIGTERM  # -SIGKILL: it outlived the stop's timeout
    values = [v for _, b in read_rrd(rrd)["value"]
              for v in b.column("Scalars:scalars").flatten().to_pylist()]
    assert sorted(values) == [float(i) for i in range(100)]
