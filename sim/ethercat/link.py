"""The virtual link: a veth pair (master end, emulator end) made and removed with `ip` (root).

`veth_up(master, slave)` creates the pair if it does not exist and sets both ends up; it refuses a
name that exists as anything but that pair. `veth_down(master)` deletes the pair (deleting one end
deletes both) if it exists. Both are idempotent and touch no other interface.
"""

from __future__ import annotations

import json
import shutil
import subprocess

__all__ = ["LinkError", "link_kind", "veth_down", "veth_up"]


class LinkError(RuntimeError):
    """The veth pair cannot be made or removed; the message says why (`ip`'s own words)."""


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    ip = shutil.which("ip")
    if ip is None:
        raise LinkError("ip: expected the iproute2 `ip` command on PATH, found none")
    return subprocess.run([ip, *args], capture_output=True, text=True, check=False)


def link_kind(name: str) -> tuple[str, str | None] | None:
    """(kind, peer name) of interface `name` ("veth" or "" for a plain device), None if absent."""
    res = _ip("-d", "-j", "link", "show", "dev", name)
    if res.returncode != 0:
        return None
    info = json.loads(res.stdout)[0]
    kind = info.get("linkinfo", {}).get("info_kind", "")
    peer = info.get("link")  # the peer's name for a veth end in the same namespace
    return kind, peer


def veth_up(master: str, slave: str) -> None:
    """Create the veth pair `master` <-> `slave` if needed and set both ends up."""
    for name in (master, slave):
        if not 1 <= len(name) <= 15:
            raise LinkError(f"interface name: expected 1..15 characters, got {name!r}")
    if master == slave:
        raise LinkError(f"interface names: expected two different names, got {master!r} twice")
    a, b = link_kind(master), link_kind(slave)
    if a is None and b is None:
        res = _ip("link", "add", master, "type", "veth", "peer", "name", slave)
        if res.returncode != 0:
            raise LinkError(f"ip link add {master} type veth peer name {slave}: "
                            f"{res.stderr.strip()}")
    elif a != ("veth", slave) or b != ("veth", master):
        raise LinkError(f"interfaces {master!r}, {slave!r}: expected absent or a veth pair of "
                        f"each other, found {master}: {a}, {slave}: {b}")
    for name in (master, slave):
        res = _ip("link", "set", name, "up")
        if res.returncode != 0:
            raise LinkError(f"ip link set {name} up: {res.stderr.strip()}")


def veth_down(master: str) -> bool:
    """Delete the veth pair whose end is `master`; False if it did not exist."""
    kind = link_kind(master)
    if kind is None:
        return False
    if kind[0] != "veth":
        raise LinkError(f"interface {master!r}: expected a veth end, found kind {kind[0]!r}")
    res = _ip("link", "del", master)
    if res.returncode != 0:
        raise LinkError(f"ip link del {master}: {res.stderr.strip()}")
    return True
