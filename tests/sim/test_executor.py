"""`sim.schema.executor`: task order, the address's source, refused workers and clusters, on an
in-process Dask `LocalCluster` (tests/rig/test_cluster.py: real scheduler and worker processes)."""

from __future__ import annotations

import importlib.metadata
import math
import socket
import time
from pathlib import Path

import pytest

from sim.schema import executor as ex
from sim.schema.executor import (
    ClusterError,
    DaskExecutor,
    LocalExecutor,
    Reporting,
    check_versions,
    cluster_address,
    connect,
    open_executor,
)

distributed = pytest.importorskip("distributed")
MINE = importlib.metadata.version("rig")


@pytest.fixture(scope="module")
def local_cluster():
    """An in-process scheduler with two thread workers."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster:
        yield cluster


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("workers", [1, 2])
def test_local_results_are_in_task_order_with_progress(workers: int) -> None:
    seen: list[tuple[int, int]] = []
    out = LocalExecutor(workers).map(math.pow, [(2.0, k) for k in range(6)],
                                     lambda d, t: seen.append((d, t)))
    assert out == [2.0**k for k in range(6)]
    assert seen == [(k, 6) for k in range(1, 7)]


def test_the_cluster_gives_the_local_results_in_task_order(local_cluster) -> None:
    executor = connect(local_cluster.scheduler_address)
    try:
        assert isinstance(executor, DaskExecutor) and executor.workers == 2
        seen: list[int] = []
        tasks = [(3.0, k) for k in range(10)]
        assert executor.map(math.pow, tasks, lambda d, t: seen.append(d)) == \
            LocalExecutor(2).map(math.pow, tasks)
        assert seen == list(range(1, 11))
    finally:
        executor.client.close()


def test_the_address_comes_from_the_option_then_the_environment(monkeypatch) -> None:
    monkeypatch.delenv("RIG_CLUSTER", raising=False)
    assert cluster_address(None) is None
    monkeypatch.setenv("RIG_CLUSTER", "tcp://env:8786")
    assert cluster_address(None) == ("tcp://env:8786", "RIG_CLUSTER")
    assert cluster_address("tcp://opt:1") == ("tcp://opt:1", "--cluster")
    monkeypatch.setenv("RIG_CLUSTER", "")
    with open_executor(None, 3) as executor:
        assert isinstance(executor, LocalExecutor) and executor.workers == 3


def test_a_scheduler_that_does_not_answer_is_named(monkeypatch) -> None:
    monkeypatch.setattr(ex, "CONNECT_TIMEOUT_S", 1.0)
    address = f"tcp://127.0.0.1:{free_port()}"
    monkeypatch.setenv("RIG_CLUSTER", address)
    with pytest.raises(ClusterError, match=f"RIG_CLUSTER {address}: no Dask scheduler answered"):
        with open_executor(None):
            pass


def test_workers_of_another_rig_version_are_refused_naming_both(local_cluster, monkeypatch
                                                                 ) -> None:
    monkeypatch.setattr(ex, "_version", lambda: "9.9.9")
    with pytest.raises(ClusterError) as info:
        connect(local_cluster.scheduler_address)
    message = str(info.value)
    assert local_cluster.scheduler_address in message and "this host has rig 9.9.9" in message
    assert message.count(f"rig {MINE}") == 2  # both workers, named with their version


def test_check_versions_names_a_worker_without_rig() -> None:
    found = {"tcp://a:1": MINE, "tcp://b:2": importlib.metadata.PackageNotFoundError("rig")}
    with pytest.raises(ClusterError, match="tcp://b:2: no rig installed") as info:
        check_versions(found, MINE, "tcp://s:8786")
    assert "tcp://a:1" not in str(info.value)
    check_versions({"tcp://a:1": MINE}, MINE, "tcp://s:8786")


class _Client:
    """A client whose one worker sees no file."""

    def run(self, fn, names, on_error):
        return {"tcp://w:1": [None for _ in names]}

    def scheduler_info(self):
        return {"workers": {"tcp://w:1": {}}}


def test_files_a_worker_does_not_see_are_refused_before_any_task(tmp_path: Path) -> None:
    run_file = tmp_path / "rep01.h5"
    run_file.write_bytes(b"x" * 10)
    with pytest.raises(ClusterError, match=r"rep01.h5: not on storage worker tcp://w:1 of "
                                           r"tcp://s:1 sees \(missing there, 10 bytes here\)"):
        DaskExecutor(_Client(), "tcp://s:1").check_visible([run_file])


def test_the_local_cluster_sees_this_hosts_files(local_cluster, tmp_path: Path) -> None:
    run_file = tmp_path / "rep01.h5"
    run_file.write_bytes(b"x" * 10)
    executor = connect(local_cluster.scheduler_address)
    try:
        executor.check_visible([run_file])
    finally:
        executor.client.close()


def test_ctrl_c_cancels_the_tasks_on_the_cluster(local_cluster) -> None:
    executor = connect(local_cluster.scheduler_address)
    cancelled: list = []
    cancel = executor.client.cancel

    def spy(futures, **kw):
        cancelled.extend(futures)
        return cancel(futures, **kw)

    def ctrl_c(done: int, total: int) -> None:
        raise KeyboardInterrupt

    executor.client.cancel = spy
    try:
        with pytest.raises(KeyboardInterrupt):
            executor.map(time.sleep, [(0.05,)] * 8, ctrl_c)
        assert len(cancelled) == 7  # all but the one whose end reached `progress`
        assert {f.status for f in cancelled} == {"cancelled"}
    finally:
        executor.client.close()


def test_reporting_gives_every_map_its_progress() -> None:
    seen: list[tuple[int, int]] = []
    executor = Reporting(LocalExecutor(1), lambda d, t: seen.append((d, t)))
    assert executor.workers == 1
    assert executor.map(abs, [(-1,), (-2,)]) == [1, 2]
    assert executor.map(abs, [(-3,)]) == [3]
    assert seen == [(1, 2), (2, 2), (1, 1)]
