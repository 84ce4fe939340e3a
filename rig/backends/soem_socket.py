"""SOEM's raw socket in this process, found and made non-blocking so its receive timeout holds.

SOEM on Linux (`nicdrv.c`, `ecx_setupnic`) opens one `AF_PACKET` socket per port and sets
`SO_RCVTIMEO` to 1 us, which the kernel rounds up to a jiffy (4 ms at HZ 250; measured 4-11 ms
per empty `recv` here): with no reply waiting, `receive_processdata(timeout_us)` sleeps that long
in `recv`, whatever `timeout_us`. SOEM's own wait (`ecx_waitinframe_red`) already loops over
`ecx_inframe` until its `timeout_us` timer expires, and treats a failed `recv` as "no frame yet";
a non-blocking socket makes each `recv` return at once, so the loop polls and the timeout is kept
to microseconds. A failed `send` (EAGAIN, a full send queue: at most SOEM's 16 frames in flight,
far below the socket's buffer) marks SOEM's buffer empty, so the frame reads as lost, as a
blocking send that timed out would.

pysoem does not expose the socket: `new_ethercat_sockets` compares this process's descriptors
(`/proc/self/fd`, `socket:[inode]`) with the ethertype-0x88A4 packet sockets of the network
namespace (`/proc/net/packet`) before and after `Master.open`. Another process's sockets (the
emulator's) are not among this process's descriptors; the descriptor is never wrapped in a Python
socket object (which would own and close it).
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Callable

__all__ = ["ETHERCAT_ETHERTYPE", "ethercat_sockets", "new_ethercat_sockets", "serving",
           "set_nonblocking"]

ETHERCAT_ETHERTYPE = 0x88A4
_PACKET_TABLE = "/proc/net/packet"
_FD_DIR = "/proc/self/fd"


def _packet_inodes() -> dict[int, int]:
    """inode -> interface index of the namespace's packet sockets for ethertype 0x88A4."""
    out = {}
    with open(_PACKET_TABLE, encoding="ascii") as table:
        header = table.readline().split()
        proto, iface, inode = (header.index(k) for k in ("Proto", "Iface", "Inode"))
        for line in table:
            cols = line.split()
            if int(cols[proto], 16) == ETHERCAT_ETHERTYPE:
                out[int(cols[inode])] = int(cols[iface])
    return out


def serving(ifindex: int) -> int:
    """How many EtherCAT packet sockets of any process in this namespace are bound to the
    interface with index `ifindex` (a master or an emulator already on it)."""
    return sum(1 for i in _packet_inodes().values() if i == ifindex)


def ethercat_sockets() -> dict[int, tuple[int, int]]:
    """This process's EtherCAT packet sockets: descriptor -> (inode, interface index)."""
    inodes = _packet_inodes()
    out = {}
    for name in os.listdir(_FD_DIR):
        try:
            target = os.readlink(f"{_FD_DIR}/{name}")
        except OSError:   # closed meanwhile (the listing's own descriptor among them)
            continue
        if target.startswith("socket:["):
            inode = int(target[8:-1])
            if inode in inodes:
                out[int(name)] = (inode, inodes[inode])
    return out


def new_ethercat_sockets(opener: Callable[[], object]) -> dict[int, tuple[int, int]]:
    """Call `opener()`; return the EtherCAT sockets it opened as `ethercat_sockets` does (by
    inode: a descriptor number freed and reused in between counts as new)."""
    before = ethercat_sockets()
    opener()
    return {fd: v for fd, v in ethercat_sockets().items() if before.get(fd) != v}


def set_nonblocking(fd: int, on: bool = True) -> None:
    """Set (or clear) O_NONBLOCK on descriptor `fd`, leaving its other status flags."""
    flags = fcntl.fcntl(fd, fcntl.F_GETFL)
    fcntl.fcntl(fd, fcntl.F_SETFL, flags | os.O_NONBLOCK if on else flags & ~os.O_NONBLOCK)
