"""`--cluster`: `rig plan`, `rig simulate transmissibility`, `rig analyze` and `rig acquire` of a
simulated campaign on a `dask scheduler` with two `dask worker` processes on loopback give the
local results; a killed worker changes nothing; a scheduler that does not answer, and `rig
acquire` of a real rig, in real time or with the live view, are refused (exit 2)."""

from __future__ import annotations

import importlib.metadata
import io
import json
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rig.campaign_cluster import on_cluster
from rig.cli.app import app
from rig.cli.common import EXIT_INPUT, task_progress
from rig.config import load_campaign
from rig.plan import predict
from rig.testing.campaign import FakeScenario, record_campaign
from sim.schema import executor as executor_module
from sim.schema.executor import connect

pytest.importorskip("distributed")
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
FIG2 = ROOT / "configs/paper/fig2.yaml"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def dask_cluster(cwd: Path, workers: int = 2, env: dict[str, str] | None = None
                 ) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    """A `dask scheduler` and `workers` one-thread `dask worker` processes (no nanny, so that a
    killed worker stays dead) on loopback, in `cwd`, the workers with `env` added to this
    environment: (address, worker processes), all ended after."""
    address = f"tcp://127.0.0.1:{free_port()}"
    dask = [sys.executable, "-m", "dask"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "cwd": cwd}
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port",
                               address.rsplit(":", 1)[1], "--no-dashboard"], **quiet)]
    try:
        procs += [subprocess.Popen([*dask, "worker", address, "--nthreads", "1", "--no-nanny",
                                    "--no-dashboard", "--name", f"w{i}"], **quiet,
                                   env={**os.environ, **(env or {})})
                  for i in range(workers)]
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=120)
        yield address, procs[1:]
    finally:  # the workers first, while the scheduler they say goodbye to is there
        for group in (procs[1:], procs[:1]):
            for p in group:
                p.terminate()
            for p in group:
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with dask_cluster(tmp_path_factory.mktemp("workers")) as (address, _):
        yield address


@pytest.fixture(autouse=True)
def _no_env_cluster(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("RIG_CLUSTER", raising=False)


def short(path: Path) -> Path:
    """The campaign with 5 s Welch segments (its 12 s chirps are too short for the default 20 s)."""
    path.write_text(path.read_text() + "analysis: {band_hz: [1, 7], resolution_hz: 0.2}\n")
    return path


def _prefixes(dask_scheduler) -> list[str]:
    return list(dask_scheduler.task_prefixes)


_prefixes.__module__ = "__main__"  # sent by value: the scheduler cannot import the tests


def ran_on(address: str) -> set[str]:
    """The names of the functions the scheduler at `address` has run tasks of."""
    from distributed import Client

    with Client(address, timeout=30) as client:
        return set(client.run_on_scheduler(_prefixes))


def run(*args: object):
    return CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": "200"})


def ok(*args: object):
    result = run(*args)
    assert result.exit_code == 0, result.output
    return result


def test_rig_plan_on_the_cluster_writes_the_local_plan(cluster: str, sim_campaign,
                                                       tmp_path: Path) -> None:
    campaign = short(sim_campaign("plan-cluster", seed=4, scenarios=("safe", "bolt-removed"),
                                  levels_n=(1, 13), duration_s=12))
    here = ok("plan", campaign, "--seeds", "3", "--workers", "1", "--out", tmp_path / "local")
    there = ok("plan", campaign, "--seeds", "3", "--cluster", cluster, "--out",
               tmp_path / "cluster")
    local = json.loads((tmp_path / "local/plan.json").read_text())
    remote = json.loads((tmp_path / "cluster/plan.json").read_text())
    assert remote == local and len(local["detections"]) == 2
    assert "run" in ran_on(cluster)  # dask names a task by its function, less the "_"
    assert there.stdout == here.stdout


def test_rig_simulate_on_the_cluster_gives_the_local_sweep(cluster: str, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    args = ["simulate", "transmissibility", FIG2, "--beta", "0.25", "4", "--rho", "0.2:2.4:12",
            "--uniform"]
    ok(*args, "--json", tmp_path / "local.json")
    monkeypatch.setenv("RIG_CLUSTER", cluster)  # the environment's address, as --cluster
    there = ok(*args, "--json", tmp_path / "cluster.json")
    assert (tmp_path / "cluster.json").read_text() == (tmp_path / "local.json").read_text()
    assert "beta 4:" in there.stdout and "solve_piece" in ran_on(cluster)


def test_rig_analyze_on_the_cluster_gives_the_local_result(cluster: str, tmp_path: Path) -> None:
    root = tmp_path / "camp"
    record_campaign(root, [FakeScenario("safe", damaged=False),
                           FakeScenario("cracked", stiffness_n_per_m=3.6e3, damaged=True)],
                    [4.0], 2, friction_force_n=1.0)
    ok("analyze", root, "--workers", "1", "--out", tmp_path / "a1", "--json",
       tmp_path / "local.json")
    ok("analyze", root, "--cluster", cluster, "--out", tmp_path / "a2", "--json",
       tmp_path / "cluster.json")
    local = json.loads((tmp_path / "local.json").read_text())
    remote = json.loads((tmp_path / "cluster.json").read_text())
    assert remote == local and local["detections"][0]["detected"]
    assert "read_record" in ran_on(cluster)


def test_a_worker_killed_mid_task_leaves_the_result_unchanged(sim_campaign,
                                                              tmp_path: Path) -> None:
    campaign = load_campaign(short(sim_campaign("kill", seed=7, scenarios=("safe", "bolt-removed"),
                                                levels_n=(13,), duration_s=12)))
    local = predict(campaign, seeds=4, workers=1)
    with dask_cluster(tmp_path) as (address, workers):
        executor = connect(address)

        def kill_one(done: int, total: int) -> None:
            if done == 1:  # the other worker is busy with a task of its own
                os.kill(workers[0].pid, signal.SIGKILL)

        try:
            remote = predict(campaign, seeds=4, executor=executor, progress=kill_one)
        finally:
            executor.client.close()
        assert workers[0].wait(timeout=20) == -signal.SIGKILL
    assert remote == local


def test_workers_of_another_rig_version_are_refused_before_any_task(sim_campaign,
                                                                    tmp_path: Path) -> None:
    # a worker whose first `rig` on its path is another release (its metadata found first)
    other = tmp_path / "other-rig"
    (other / "rig-9.9.9.dist-info").mkdir(parents=True)
    (other / "rig-9.9.9.dist-info/METADATA").write_text(
        "Metadata-Version: 2.1\nName: rig\nVersion: 9.9.9\n")
    campaign = short(sim_campaign("versions", seed=1, scenarios=("safe", "bolt-removed"),
                                  levels_n=(13,), duration_s=12))
    with dask_cluster(tmp_path, workers=1, env={"PYTHONPATH": str(other)}) as (address, _):
        result = run("plan", campaign, "--seeds", "2", "--cluster", address, "--out",
                     tmp_path / "out")
        assert "run" not in ran_on(address)
    assert result.exit_code == EXIT_INPUT, result.output
    mine = importlib.metadata.version("rig")
    assert f"{address}: workers refused, this host has rig {mine}: " in result.stderr
    assert ": rig 9.9.9 (install rig" in result.stderr
    assert not (tmp_path / "out/plan.json").exists()


def test_task_progress_on_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    stream = io.StringIO()
    stream.isatty = lambda: True  # type: ignore[method-assign]
    monkeypatch.setattr(sys, "stderr", stream)
    report = task_progress("rig plan")
    report(1, 2)
    report(2, 2)
    assert stream.getvalue().startswith("\rrig plan: 1/2 tasks, ETA ")
    assert "\rrig plan: 2/2 tasks, ETA 0 s" in stream.getvalue()
    assert stream.getvalue().endswith("\n")


@pytest.fixture
def short_wait(monkeypatch: pytest.MonkeyPatch) -> None:
    """A scheduler waited for 0.5 s, not 5 (nothing listens: the wait is all the test takes)."""
    monkeypatch.setattr(executor_module, "CONNECT_TIMEOUT_S", 0.5)


def test_a_scheduler_that_does_not_answer_exits_2_naming_it(sim_campaign, short_wait) -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    result = run("plan", sim_campaign("nobody", seed=1, scenarios=("safe", "bolt-removed")),
                 "--cluster", address)
    assert result.exit_code == EXIT_INPUT
    assert f"--cluster {address}: no Dask scheduler answered within 0.5 s" in result.stderr


def test_rig_acquire_refuses_a_cluster_for_a_rig_a_paced_run_or_the_live_view(
        sim_campaign, tmp_path: Path, short_wait) -> None:
    sim = sim_campaign("real", seed=1)
    real = tmp_path / "real-rig.yaml"
    real.write_text(sim.read_text().replace(
        f"backend: sim, plant: {ROOT / 'configs/plant/pantograph.yaml'}",
        f"backend: ethercat, bus: {ROOT / 'configs/rig/reference.yaml'}"))
    for path, extra, why in [
            (real, ["--no-view"], "rig.backend: ethercat is a real rig"),
            (sim, ["--no-view", "--realtime"], "--realtime: a paced run goes on this host's loop"),
            (sim, ["--view"], "--view/--rrd/--serve: the live view shows this host's runs")]:
        result = run("acquire", path, "--cluster", "tcp://127.0.0.1:1", "--yes", *extra,
                     "--out", tmp_path / path.stem)
        assert result.exit_code == EXIT_INPUT, result.output
        assert f"--cluster tcp://127.0.0.1:1: refused for {path}: {why}" in result.stderr
        assert not (tmp_path / path.stem).exists()
    address = f"tcp://127.0.0.1:{free_port()}"
    result = run("acquire", sim, "--cluster", address, "--yes", "--out", tmp_path / "none")
    assert result.exit_code == EXIT_INPUT, result.output
    assert f"--cluster {address}: no Dask scheduler answered within 0.5 s" in result.stderr
    assert not (tmp_path / "none").exists()


def _runs(folder: Path) -> dict[str, tuple]:
    """Each run file's recorded columns and stop record, by its path in the folder."""
    import h5py

    found = {}
    for path in sorted((folder / "runs").rglob("*.h5")):
        with h5py.File(path, "r") as f:
            status = f["stop"].attrs.get("status", b"")
            status = status.decode() if isinstance(status, bytes) else status
            found[str(path.relative_to(folder))] = (f["samples"][()].tobytes(), status)
    return found


def _acquire_campaign(sim_campaign) -> Path:
    return short(sim_campaign("acq-cluster", seed=5, scenarios=("safe", "bolt-removed"),
                              levels_n=(5, 13), repetitions=2, duration_s=12))


def test_rig_acquire_of_a_simulated_campaign_on_the_cluster_writes_the_local_runs(
        cluster: str, sim_campaign, tmp_path: Path) -> None:
    """The same run files (samples byte for byte, status) and the same analysis as local
    processes; the folder holds no partial file; the tasks ran on the cluster."""
    campaign = _acquire_campaign(sim_campaign)
    ok("acquire", campaign, "--yes", "--no-view", "--out", tmp_path / "local")
    there = ok("acquire", campaign, "--yes", "--no-view", "--cluster", cluster, "--out",
               tmp_path / "remote")
    local, remote = _runs(tmp_path / "local"), _runs(tmp_path / "remote")
    assert len(local) == 8 and remote == local
    assert {status for _, status in local.values()} == {"complete"}
    assert not list((tmp_path / "remote").rglob("*.part"))
    assert "run_group_detached" in ran_on(cluster) and "8 complete" in there.stdout + there.stderr
    for name in ("local", "remote"):
        ok("analyze", tmp_path / name, "--workers", "1", "--json", tmp_path / f"{name}.json")
    a, b = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("local", "remote"))
    assert a["detections"] == b["detections"] and a["modes"] == b["modes"]


def test_a_worker_killed_mid_acquisition_leaves_the_runs_unchanged(sim_campaign,
                                                                   tmp_path: Path) -> None:
    """SIGKILL of a worker once the first group is back: Dask runs its task again on the other;
    the folder gets the runs of a local campaign, complete."""
    from rig.campaign import RunEnded, Selection, run_campaign

    campaign = load_campaign(_acquire_campaign(sim_campaign))
    common = {"selection": Selection(), "resume": False, "realtime": False,
              "confirm": lambda _: True}
    run_campaign(campaign, out=tmp_path / "local", report=lambda _: None, workers=1, **common)
    with dask_cluster(tmp_path) as (address, workers):
        executor = connect(address)

        def kill_one(event: object) -> None:
            if isinstance(event, RunEnded) and workers[0].poll() is None:
                os.kill(workers[0].pid, signal.SIGKILL)

        try:
            summaries = run_campaign(campaign, out=tmp_path / "remote", report=kill_one,
                                     elsewhere=on_cluster(executor), **common)
        finally:
            executor.client.close()
        assert workers[0].wait(timeout=20) == -signal.SIGKILL
    assert [s.status for s in summaries] == ["complete"] * 8
    assert _runs(tmp_path / "remote") == _runs(tmp_path / "local")


def test_a_stop_cancels_the_groups_not_done_and_resume_completes_them(
        cluster: str, sim_campaign, tmp_path: Path) -> None:
    """Ctrl-C (the stop signals' flag) once the first group is back: the groups not back are
    cancelled and leave nothing in the folder; `--resume` on the cluster runs the rest."""
    from rig.campaign import RunEnded, Selection, run_campaign
    from rig.loop.signals import StopSignals

    path = _acquire_campaign(sim_campaign)
    stop = StopSignals()

    def ctrl_c(event: object) -> None:
        if isinstance(event, RunEnded):
            stop.set(signal.SIGINT)

    executor = connect(cluster)
    try:
        summaries = run_campaign(load_campaign(path), out=tmp_path / "out",
                                 selection=Selection(), resume=False, realtime=False,
                                 confirm=lambda _: True, report=ctrl_c,
                                 elsewhere=on_cluster(executor), stop=stop)
    finally:
        executor.client.close()
    first = _runs(tmp_path / "out")
    assert len(summaries) == len(first) == 2  # one group of 2 repetitions, whole
    assert {status for _, status in first.values()} == {"complete"}
    assert not list((tmp_path / "out").rglob("*.part"))
    ok("acquire", path, "--yes", "--no-view", "--resume", "--cluster", cluster, "--out",
       tmp_path / "out")
    after = _runs(tmp_path / "out")
    assert len(after) == 8 and {s for _, s in after.values()} == {"complete"}
    assert all(after[k] == v for k, v in first.items())
