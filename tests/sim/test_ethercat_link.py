"""sim.ethercat.link: the veth pair is made and removed idempotently and touches nothing else."""

from __future__ import annotations

import os

import pytest

from sim.ethercat.link import LinkError, link_kind, veth_down, veth_up


@pytest.fixture
def names():
    if os.geteuid() != 0:
        pytest.skip("a veth pair needs root")
    tag = os.getpid() % 100000
    master, emulator = f"lkm{tag}t", f"lks{tag}t"
    yield master, emulator
    if link_kind(master) is not None:
        veth_down(master)


def test_up_and_down_are_idempotent(names):
    master, emulator = names
    try:
        veth_up(master, emulator)
    except LinkError as exc:
        pytest.skip(f"cannot make a veth pair: {exc}")
    veth_up(master, emulator)
    assert link_kind(master) == ("veth", emulator)
    assert link_kind(emulator) == ("veth", master)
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
