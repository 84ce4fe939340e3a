"""sim.ethercat.link: the veth pair is made and removed idempotently and touches nothing else;
`rig bus virtual down` removes only a pair rig made."""

from __future__ import annotations

import json
import os
import subprocess

import pytest
from typer.testing import CliRunner

from rig.cli.app import app
from sim.ethercat.link import MARK, LinkError, link_kind, veth_down, veth_up


@pytest.fixture
def names():
    if os.geteuid() != 0:
        pytest.skip("a veth pair needs root")
    tag = os.getpid() % 100000
    master, emulator = f"lkm{tag}t", f"lks{tag}t"
    yield master, emulator
    if link_kind(master) is not None:
        subprocess.run(["ip", "link", "del", master], check=False)


def _alias(name: str) -> str:
    shown = subprocess.run(["ip", "-d", "-j", "link", "show", "dev", name], check=True,
                           capture_output=True, text=True)
    return json.loads(shown.stdout)[0].get("ifalias", "")


def test_up_and_down_are_idempotent(names):
    master, emulator = names
    try:
        veth_up(master, emulator)
    except LinkError as exc:
        pytest.skip(f"cannot make a veth pair: {exc}")
    veth_up(master, emulator)
    assert link_kind(master) == ("veth", emulator)
    assert link_kind(emulator) == ("veth", master)
    assert _alias(master) == _alias(emulator) == MARK  # visible in `ip -d link show`
    assert veth_down(master) is True
    assert link_kind(master) is None and link_kind(emulator) is None
    assert veth_down(master) is False


@pytest.mark.parametrize("master, emulator, match", [
    ("lo", "lks0t", "expected absent or a veth pair of each other"),
    ("a" * 16, "b", "expected 1..15 characters"),
    ("same0", "same0", "expected two different names"),
])
def test_existing_or_bad_names_are_refused(names, master, emulator, match):
    with pytest.raises(LinkError, match=match):
        veth_up(master, emulator)
    assert link_kind("lo") == ("", None)


def test_down_refuses_a_device_that_is_not_a_veth(names):
    with pytest.raises(LinkError, match="expected a veth end, found kind ''"):
        veth_down("lo")


def test_virtual_down_refuses_a_veth_pair_rig_did_not_make_and_leaves_it(names):
    master, emulator = names
    made = subprocess.run(["ip", "link", "add", master, "type", "veth", "peer", "name", emulator],
                          capture_output=True, text=True, check=False)
    if made.returncode != 0:
        pytest.skip(f"cannot make a veth pair: {made.stderr}")
    result = CliRunner().invoke(app, ["bus", "virtual", "down", "--master", master])
    assert result.exit_code == 2, result.output
    assert f"interface {master!r}: expected a veth pair made by rig (alias {MARK!r})" in (
        result.output)
    assert link_kind(master) == ("veth", emulator) and link_kind(emulator) == ("veth", master)
    veth_up(master, emulator)  # a pair found is used as it is, and stays unmarked
    with pytest.raises(LinkError, match="left as it is"):
        veth_down(emulator)
    assert link_kind(master) == ("veth", emulator)


@pytest.mark.parametrize("args, match", [
    (["down", "--master", "x" * 16], "interface name 'xxxxxxxxxxxxxxxx': expected 1..15 "
                                     "characters, got 16"),
    (["down", "--master", ""], "interface name '': expected 1..15 characters, got 0"),
    (["down", "--master", "ecm 0"], "interface name 'ecm 0': expected only letters, digits"),
    (["down", "--master=-dev"], "interface name '-dev': expected only letters"),
    (["up", "--emulator", "../ecs0"], "interface name '../ecs0': expected only letters"),
    (["up", "--master", "ecm0/x"], "interface name 'ecm0/x': expected only letters"),
])
def test_virtual_refuses_a_bad_interface_name_before_running_ip(args, match, monkeypatch):
    monkeypatch.setattr("shutil.which", lambda _: pytest.fail("ip was looked up"))
    result = CliRunner().invoke(app, ["bus", "virtual", *args])
    assert result.exit_code == 2, result.output
    assert match in result.output
    assert "Traceback" not in result.output
