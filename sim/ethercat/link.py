"""The virtual link: a veth pair (master end, emulator end) made and removed with `ip` (root).

`veth_up(master, slave)` creates the pair if it does not exist, marks both ends as rig's (the
interface alias `MARK`, shown by `ip -d link show`) and sets both ends up; it refuses a name that
exists as anything but that pair (a pair found is used as it is, unmarked). `veth_down(master)`
deletes the pair (deleting one end deletes both) if it exists, and only if it carries the mark: an
interface rig did not make is refused and left. Both are idempotent and touch no other interface;
both refuse a name that is not an interface name (`check_name`) before running `ip`.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

__all__ = ["MARK", "LinkError", "check_name", "link_kind", "veth_down", "veth_up"]

MARK = "rig-emulated-segment"
"""The interface alias of both ends of a pair `veth_up` made."""

_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,14}")


class LinkError(RuntimeError):
    """The veth pair cannot be made or removed; the message says why (`ip`'s own words)."""


def check_name(name: str) -> None:
    """Refuse (LinkError) what is not a Linux interface name rig uses: 1..15 characters (the
    kernel's IFNAMSIZ less the NUL), letters, digits, `_`, `.`, `-`, not starting with `.` or `-`
    (`ip` would read a leading `-` as an option)."""
    if not 1 <= len(name) <= 15:
        raise LinkError(f"interface name {name!r}: expected 1..15 characters, got {len(name)}")
    if not _NAME.fullmatch(name):
        raise LinkError(f"interface name {name!r}: expected only letters, digits, '_', '.' and "
                        f"'-', not starting with '.' or '-'")


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    ip = shutil.which("ip")
    if ip is None:
        raise LinkError("ip: expected the iproute2 `ip` command on PATH, found none")
    return subprocess.run([ip, *args], capture_output=True, text=True, check=False)


def _show(name: str) -> dict | None:
    """`ip -d -j link show dev name`'s record of the interface, None if absent."""
    res = _ip("-d", "-j", "link", "show", "dev", name)
    return json.loads(res.stdout)[0] if res.returncode == 0 else None


def link_kind(name: str) -> tuple[str, str | None] | None:
    """(kind, peer name) of interface `name` ("veth" or "" for a plain device), None if absent."""
    info = _show(name)
    if info is None:
        return None
    return _kind(info), info.get("link")  # "link": a veth end's peer in the same namespace


def _kind(info: dict) -> str:
    return info.get("linkinfo", {}).get("info_kind", "")


def veth_up(master: str, slave: str) -> None:
    """Create the veth pair `master` <-> `slave` if needed (marked `MARK`), set both ends up."""
    for name in (master, slave):
        check_name(name)
    if master == slave:
        raise LinkError(f"interface names: expected two different names, got {master!r} twice")
    a, b = link_kind(master), link_kind(slave)
    if a is None and b is None:
        res = _ip("link", "add", master, "type", "veth", "peer", "name", slave)
        if res.returncode != 0:
            raise LinkError(f"ip link add {master} type veth peer name {slave}: "
                            f"{res.stderr.strip()}")
        for name in (master, slave):
            res = _ip("link", "set", "dev", name, "alias", MARK)
            if res.returncode != 0:
                _ip("link", "del", master)
                raise LinkError(f"ip link set dev {name} alias {MARK}: {res.stderr.strip()}")
    elif a != ("veth", slave) or b != ("veth", master):
        raise LinkError(f"interfaces {master!r}, {slave!r}: expected absent or a veth pair of "
                        f"each other, found {master}: {a}, {slave}: {b}")
    for name in (master, slave):
        res = _ip("link", "set", name, "up")
        if res.returncode != 0:
            raise LinkError(f"ip link set {name} up: {res.stderr.strip()}")


def veth_down(master: str) -> bool:
    """Delete the veth pair whose end is `master` if rig made it; False if it did not exist."""
    check_name(master)
    info = _show(master)
    if info is None:
        return False
    kind = _kind(info)
    if kind != "veth":
        raise LinkError(f"interface {master!r}: expected a veth end, found kind {kind!r}; "
                        f"left as it is")
    if info.get("ifalias") != MARK:
        raise LinkError(f"interface {master!r}: expected a veth pair made by rig (alias {MARK!r}), "
                        f"found alias {info.get('ifalias', '')!r}; left as it is (if it is yours "
                        f"to remove: ip link del {master})")
    res = _ip("link", "del", master)
    if res.returncode != 0:
        raise LinkError(f"ip link del {master}: {res.stderr.strip()}")
    return True
