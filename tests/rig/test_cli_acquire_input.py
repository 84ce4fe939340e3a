"""`rig acquire` on bad input: exit 2 with a message naming the value (and the choices), no
traceback, and nothing made (no campaign folder)."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rig.cli.app import app
from rig.cli.common import EXIT_INPUT


def acquire(path: Path, out: Path, *args: str):
    return CliRunner().invoke(app, ["acquire", str(path), "--out", str(out), "--yes",
                                    "--no-view", *args])


@pytest.mark.parametrize("args, message", [
    (["--levels", "99"], "error: --levels: expected levels of the campaign (5 N), got 99\n"),
    (["--levels", "5", "99", "0.5"],
     "error: --levels: expected levels of the campaign (5 N), got 99, 0.5\n"),
    (["--scenario", "nope"],
     "error: --scenario: expected scenarios of the campaign (safe, bolt-removed), got nope\n"),
    (["--repetitions", "0"], "error: --repetitions: expected >= 1, got 0\n"),
])
def test_a_selection_of_nothing_the_campaign_has_exits_2_and_makes_nothing(
        tmp_path: Path, sim_campaign, args: list[str], message: str) -> None:
    path = sim_campaign("short", seed=1, scenarios=("safe", "bolt-removed"))
    result = acquire(path, tmp_path / "out", *args, "--rrd", str(tmp_path / "live.rrd"))
    assert result.exit_code == EXIT_INPUT and isinstance(result.exception, SystemExit)
    assert result.output == message
    assert not (tmp_path / "out").exists() and not (tmp_path / "live.rrd").exists()


def _laughs(levels: int) -> str:
    return "name: &l0 lol\n" + "".join(f"x{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]\n"
                                       for i in range(1, levels + 1))


@pytest.mark.parametrize("content, message", [
    (_laughs(9).encode(), ":6: the file stands for more than 10000 values (aliases count "
                          "their anchor's values each time they are used)"),
    (b"name: &n [*n]\n", ":1: recursive alias *n (used inside its own anchor &n)"),
    ("name: café\n".encode("latin-1"), ":1: not UTF-8 text (byte 0xe9 at column 10); save the "
                                       "file as UTF-8"),
    (b"name: !!python/name:os.system\n", ":1: name: unsupported tag !!python/name:os.system "
                                         "(only plain values, lists and mappings are read)"),
    (b"name: x\ndescription: " + b"y" * (2 << 20) + b"\n",   # was copied into every run file
     f":1: the file is {(2 << 20) + 22} bytes; a configuration file has at most 1048576 "
     "(1 MiB)"),
])
def test_a_hostile_campaign_file_exits_2_naming_file_and_line(
        tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "hostile.yaml"
    path.write_bytes(content)
    result = acquire(path, tmp_path / "out")
    assert result.exit_code == EXIT_INPUT and isinstance(result.exception, SystemExit)
    assert result.output == f"{path}{message}\n"
    assert not (tmp_path / "out").exists()


def test_a_full_disk_names_the_run_file_and_leaves_no_half_made_file(
        tmp_path: Path, sim_campaign, monkeypatch: pytest.MonkeyPatch) -> None:
    # it said "error: None: Unable to synchronously create file (...)" and left a zero-byte file
    import h5py

    def full(name: str | Path, *args: object, **kwargs: object) -> None:
        Path(name).write_bytes(b"")   # HDF5 has made the file when its first write fails
        raise OSError(errno.ENOSPC, "Unable to synchronously create file (file write failed: "
                                    f"filename = '{name}', errno = 28, error message = 'No "
                                    "space left on device', total write size = 48)")

    monkeypatch.setattr(h5py, "File", full)
    out = tmp_path / "out"
    result = acquire(sim_campaign("short", seed=1), out, "--workers", "1")
    assert result.exit_code == EXIT_INPUT and isinstance(result.exception, SystemExit)
    run = out / "runs/safe/L1-5N/rep01.h5"
    assert result.output.splitlines()[-1] == (f"error: cannot write {run}: disk full (No space "
                                              "left on device)")
    assert not list(out.rglob("*.h5"))


@pytest.fixture
def small_disk(tmp_path: Path):
    """A 4 MiB tmpfs (root): `fill(left_kib)` leaves about `left_kib` KiB of it free."""
    import os
    import subprocess

    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    disk = tmp_path / "disk"
    disk.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(disk)], check=True)

    def fill(left_kib: int) -> Path:
        for p in disk.iterdir():
            subprocess.run(["rm", "-rf", str(p)], check=True)
        free_kib = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize // 1024
        (disk / "fill").write_bytes(b"\0" * max(free_kib - left_kib, 0) * 1024)
        return disk

    yield fill
    subprocess.run(["umount", str(disk)], check=True)


@pytest.mark.parametrize("left_kib", [2, 8, 16, 40, 200])
def test_a_real_full_disk_exits_2_naming_a_file_and_leaves_every_file_whole(
        sim_campaign, small_disk, left_kib: int) -> None:
    """On a full tmpfs, at every point of the folder's making (the lock file, campaign.yaml, the
    manifest, a run file: HDF5 could crash its worker when the disk filled inside its start
    record): exit 2, `error: cannot write FILE: ...` naming a file of the folder, no traceback,
    no half-written file (`rig.files.write_whole`, the recorder's space check)."""
    import subprocess
    import sys

    from analysis.dataset import read_status

    out = small_disk(left_kib) / "out"
    result = subprocess.run([sys.executable, "-m", "rig", "acquire",
                             str(sim_campaign("full", seed=1)), "--out", str(out), "--yes",
                             "--no-view"], capture_output=True, text=True, timeout=300)
    assert result.returncode == EXIT_INPUT, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith(f"error: cannot write {out}/") and "No space left on device" in last
    assert not list(out.rglob("*.part"))
    for run in out.rglob("*.h5"):  # a run started before the disk was full is a whole run file
        assert read_status(run) in ("complete", "aborted")
    if (out / "campaign.yaml").exists():
        assert (out / "campaign.yaml").read_text().startswith("name: full")
