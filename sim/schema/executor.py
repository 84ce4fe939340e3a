"""Where parallel work runs: local processes (the default) or a Dask cluster (`--cluster`).

    with open_executor(cluster=None, workers=4) as ex:      # or cluster="tcp://host:8786"
        results = ex.map(fn, [(a1, b1), (a2, b2), ...])     # task order, not completion order

`rig plan`, `rig simulate`'s sweeps and `rig analyze` submit their units of work (a run, a piece
of a sweep, a run file's FRF) through one `Executor`. `LocalExecutor` is a process pool (one
task list in this process for one worker), as before. `DaskExecutor` is a `dask.distributed`
client of a running scheduler: before any task it waits `CONNECT_TIMEOUT_S` for the scheduler
and a worker, and refuses workers whose installed `rig` is missing or of another version than
this one's. The workers return the data; the caller writes every file (docs/cluster.md). Dask
re-runs the task of a worker lost mid-task on another worker. Ctrl-C cancels the tasks not done.

A task whose process dies (a crash in a C library on a crafted file, the OOM killer) is given to
the caller's `crashed(index, why)`, whose value stands for its result, when the caller passes
one: locally the pool is then broken for every task not done, so those run again each in a
process of its own (`workers` at a time), and only the one that dies again is `crashed`; on Dask,
a task that killed its workers (`distributed.KilledWorker`) is. Without `crashed`, the error is
raised.
The address is `--cluster`, else the `RIG_CLUSTER` environment variable, else local.

Here because `sim` (the sweeps), `analysis` and `rig` all use it and `sim.schema` is the bottom
they share; it imports nothing of the project (the task functions come from the callers).
"""

from __future__ import annotations

import importlib.metadata
import os
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import closing, contextmanager
from pathlib import Path
from typing import Any, Protocol

__all__ = ["CLUSTER_ENV", "CONNECT_TIMEOUT_S", "ClusterError", "Crashed", "DaskExecutor",
           "Executor", "LocalExecutor", "Progress", "Reporting", "Stop", "check_versions",
           "cluster_address", "connect", "open_executor"]

CLUSTER_ENV = "RIG_CLUSTER"
CONNECT_TIMEOUT_S = 5.0  # for the scheduler, then as long again for a first worker
DIST = "rig"             # the distribution whose version workers must share

Progress = Callable[[int, int], None]
"""Called with (tasks done, tasks in all) after each task ends."""
Stop = Callable[[], bool]
"""Polled while tasks run (every POLL_S): True cancels the tasks not done."""
Crashed = Callable[[int, str], Any]
"""Called with (task index, why) for a task whose process died: its result instead."""
POLL_S = 0.2


class ClusterError(ValueError):
    """A cluster that cannot take the work: the message names the address or worker."""


class Executor(Protocol):
    """Runs `fn(*args)` for each task's args: `map` returns the results in task order,
    `completed` yields (task index, result) as tasks end, until `stop()` says to stop."""

    workers: int

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple],
            progress: Progress | None = None, crashed: Crashed | None = None) -> list[Any]: ...

    def completed(self, fn: Callable[..., Any], tasks: Sequence[tuple],
                  stop: Stop | None = None,
                  crashed: Crashed | None = None) -> Iterator[tuple[int, Any]]: ...

    def check_visible(self, paths: Sequence[Path]) -> None: ...


class LocalExecutor:
    """`workers` local processes (1: in this process)."""

    def __init__(self, workers: int) -> None:
        self.workers = max(1, int(workers))

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple],
            progress: Progress | None = None, crashed: Crashed | None = None) -> list[Any]:
        """Results of `fn(*t)` for each task `t`, in task order."""
        return _ordered(self.completed(fn, tasks, crashed=crashed), len(tasks), progress)

    def completed(self, fn: Callable[..., Any], tasks: Sequence[tuple],
                  stop: Stop | None = None,
                  crashed: Crashed | None = None) -> Iterator[tuple[int, Any]]:
        """(index, result of `fn(*t)`) for each task `t` as it ends; `stop()` True (polled) or
        a failed task drops the tasks not started; a dead process: the module docstring."""
        if self.workers == 1 or len(tasks) <= 1:
            for i, t in enumerate(tasks):
                if stop is not None and stop():
                    return
                yield i, fn(*t)
            return
        left = set(range(len(tasks)))
        pool = ProcessPoolExecutor(min(self.workers, len(tasks)))
        try:
            futures = {pool.submit(fn, *t): i for i, t in enumerate(tasks)}
            pending = set(futures)
            while pending and not (stop is not None and stop()):
                done, pending = futures_wait(pending, timeout=POLL_S,
                                             return_when=FIRST_COMPLETED)
                for future in done:
                    if stop is not None and stop():
                        return  # the rest of this batch too: dropped, not reported
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        if crashed is None:
                            raise
                        pending = set()
                        break
                    left.discard(futures[future])
                    yield futures[future], result
        finally:  # Ctrl-C, a stop or a failed task: the queued tasks are dropped
            pool.shutdown(wait=True, cancel_futures=True)
        if left and crashed is not None and not (stop is not None and stop()):
            yield from self._one_process_each(fn, tasks, sorted(left), stop, crashed)

    def _one_process_each(self, fn: Callable[..., Any], tasks: Sequence[tuple],
                          indices: list[int], stop: Stop | None,
                          crashed: Crashed) -> Iterator[tuple[int, Any]]:
        """The tasks `indices`, each in a pool of one process of its own, `workers` at a time:
        a process that dies loses its task only (`crashed`)."""
        queue = list(indices)
        running: dict[Future[Any], tuple[int, ProcessPoolExecutor]] = {}
        try:
            while queue or running:
                while queue and len(running) < self.workers:
                    i, pool = queue.pop(0), ProcessPoolExecutor(1)
                    running[pool.submit(fn, *tasks[i])] = (i, pool)
                done, _ = futures_wait(running, timeout=POLL_S, return_when=FIRST_COMPLETED)
                for future in done:
                    i, pool = running.pop(future)
                    pool.shutdown(wait=True)
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        result = crashed(i, "its process died (killed by a signal or a crash "
                                            "in a C library)")
                    yield i, result
                if stop is not None and stop():
                    return
        finally:
            for _, pool in running.values():
                pool.shutdown(wait=True, cancel_futures=True)

    def check_visible(self, paths: Sequence[Path]) -> None:
        """Local workers see this host's files."""


class DaskExecutor:
    """Tasks on the workers of a Dask scheduler, through a `dask.distributed.Client`."""

    def __init__(self, client: Any, address: str) -> None:
        self.client = client
        self.address = address
        self.workers = max(1, len(client.scheduler_info().get("workers", {})))

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple],
            progress: Progress | None = None, crashed: Crashed | None = None) -> list[Any]:
        """Results of `fn(*t)` for each task `t`, in task order, whichever worker ends first."""
        return _ordered(self.completed(fn, tasks, crashed=crashed), len(tasks), progress)

    def completed(self, fn: Callable[..., Any], tasks: Sequence[tuple],
                  stop: Stop | None = None,
                  crashed: Crashed | None = None) -> Iterator[tuple[int, Any]]:
        """(index, result of `fn(*t)`) for each task `t` as it ends, on the cluster's workers;
        `stop()` True (polled), Ctrl-C or a failed task cancels the others; a task that killed
        its workers: the module docstring."""
        from distributed import KilledWorker, as_completed

        futures = {self.client.submit(fn, *t, pure=False): i for i, t in enumerate(tasks)}
        pending = set(futures)
        ended = as_completed(list(futures), loop=self.client.loop)
        try:
            while pending and not (stop is not None and stop()):
                batch = [next(ended)] if stop is None else ended.next_batch(block=False)
                if not batch:
                    time.sleep(POLL_S)
                for future in batch:
                    if stop is not None and stop():
                        return  # the rest of the batch too: cancelled, not reported
                    pending.discard(future)
                    try:
                        result = future.result()
                    except KilledWorker as exc:
                        if crashed is None:
                            raise
                        result = crashed(futures[future], f"it killed its workers ({exc})")
                    yield futures[future], result
        finally:
            if pending:
                self.client.cancel(list(pending))

    def check_visible(self, paths: Sequence[Path]) -> None:
        """Every worker sees each of `paths` with this host's size, before any task runs."""
        names = [str(Path(p).absolute()) for p in paths]
        here = _sizes(names)
        for worker, there in self.client.run(_sizes, names, on_error="return").items():
            if isinstance(there, BaseException):
                raise ClusterError(f"{self.address}: worker {worker} could not look at the "
                                   f"files: {type(there).__name__}: {there}")
            for name, size, seen in zip(names, here, there, strict=True):
                if seen != size:
                    raise ClusterError(
                        f"{name}: not on storage worker {worker} of {self.address} sees "
                        f"({'missing' if seen is None else f'{seen} bytes'} there, {size} "
                        f"bytes here); put the data on a shared file system, or run without "
                        f"--cluster")


class Reporting:
    """`inner`, reporting the progress of every `map` to `progress` (for callers, such as the
    sweeps of a study, that do not take a progress callback of their own)."""

    def __init__(self, inner: Executor, progress: Progress) -> None:
        self.inner = inner
        self.progress = progress
        self.workers = inner.workers

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple],
            progress: Progress | None = None, crashed: Crashed | None = None) -> list[Any]:
        """`inner.map`, reporting to `progress` or else this one's."""
        return self.inner.map(fn, tasks, progress or self.progress, crashed)

    def completed(self, fn: Callable[..., Any], tasks: Sequence[tuple],
                  stop: Stop | None = None,
                  crashed: Crashed | None = None) -> Iterator[tuple[int, Any]]:
        """`inner.completed`, reporting each task's end."""
        for done, item in enumerate(self.inner.completed(fn, tasks, stop, crashed), start=1):
            self.progress(done, len(tasks))
            yield item

    def check_visible(self, paths: Sequence[Path]) -> None:
        """`inner.check_visible`."""
        self.inner.check_visible(paths)


def _ordered(completed: Iterator[tuple[int, Any]], n: int,
             progress: Progress | None) -> list[Any]:
    results: list[Any] = [None] * n
    with closing(completed):  # an exception here (Ctrl-C in `progress`) cancels the rest now
        for done, (i, result) in enumerate(completed, start=1):
            results[i] = result
            if progress is not None:
                progress(done, n)
    return results


def _sizes(names: list[str]) -> list[int | None]:
    """Each file's size (bytes), None where it is missing (run on each worker)."""
    return [os.stat(n).st_size if os.path.isfile(n) else None for n in names]


def cluster_address(option: str | None) -> tuple[str, str] | None:
    """(address, where it came from) of `--cluster`, else of RIG_CLUSTER; None: run locally."""
    if option:
        return option, "--cluster"
    env = os.environ.get(CLUSTER_ENV, "").strip()
    return (env, CLUSTER_ENV) if env else None


def check_versions(found: dict[str, Any], mine: str, address: str) -> None:
    """Refuse workers whose rig version (`found`: worker -> version or the error of looking it up)
    is not `mine`, naming each such worker and what it has."""
    bad = {w: ("no rig installed" if isinstance(v, BaseException) else f"rig {v}")
           for w, v in sorted(found.items()) if v != mine}
    if bad:
        raise ClusterError(f"{address}: workers refused, this host has rig {mine}: "
                           + "; ".join(f"{w}: {v}" for w, v in bad.items())
                           + f" (install rig {mine} on every worker)")


def _version() -> str:
    try:
        return importlib.metadata.version(DIST)
    except importlib.metadata.PackageNotFoundError:
        raise ClusterError("--cluster: rig is not installed on this host (pip install -e "
                           "'.[cluster]'): its version cannot be compared with the workers'"
                           ) from None


def connect(address: str, origin: str = "--cluster") -> DaskExecutor:
    """A client of the scheduler at `address` with at least one worker of this rig version."""
    try:
        from distributed import Client
    except ImportError:
        raise ClusterError(f"{origin} {address}: needs dask.distributed, not installed here: "
                           "pip install 'rig[cluster]'") from None
    mine = _version()
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(f"{origin} {address}: no Dask scheduler answered within "
                           f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}: {exc})") from None
    try:
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            raise ClusterError(f"{origin} {address}: the scheduler has no worker (waited "
                               f"{CONNECT_TIMEOUT_S:g} s); start `dask worker {address}`"
                               ) from None
        check_versions(client.run(importlib.metadata.version, DIST, on_error="return"),
                       mine, address)
        return DaskExecutor(client, address)
    except BaseException:
        client.close()
        raise


@contextmanager
def open_executor(cluster: str | None = None, workers: int | None = None) -> Iterator[Executor]:
    """The cluster of `cluster_address(cluster)`, else `workers` local processes (default one
    per core); a cluster's client is closed at the end."""
    where = cluster_address(cluster)
    if where is None:
        yield LocalExecutor(workers or os.cpu_count() or 1)
        return
    executor = connect(*where)
    try:
        yield executor
    finally:
        executor.client.close()
