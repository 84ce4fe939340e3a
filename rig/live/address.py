"""Where the live view's hub listens (`--bind`) and where rig connects to it.

rerun's gRPC server has no authentication, so a bind address other hosts can reach is said on
stderr (`EXPOSED_WARNING`). rig itself only ever connects to this host: to loopback for the
wildcard addresses (`0.0.0.0`, `::`), else to the bind address, which must be one of this host's
(the kernel lets a socket bind it). Anything else is refused before any connection is tried.
"""

from __future__ import annotations

import ipaddress
import socket
from dataclasses import dataclass
from pathlib import Path

__all__ = ["BindAddress", "BindError", "bind_address"]

_WILDCARD_PROBE = {"0.0.0.0": "127.0.0.1", "::": "::1"}
_NONLOCAL_BIND = {4: Path("/proc/sys/net/ipv4/ip_nonlocal_bind"),
                  6: Path("/proc/sys/net/ipv6/ip_nonlocal_bind")}


class BindError(ValueError):
    """The --bind address is not one rig serves on; the message names it and says why."""


@dataclass(frozen=True)
class BindAddress:
    """`bind`: what rerun listens on; `probe`: this host's address that rig connects to (the
    port check, the streams, a viewer); `exposed`: other hosts can reach the server."""

    bind: str
    probe: str
    exposed: bool

    def url(self, port: int) -> str:
        """The hub's proxy URL on `probe` (an IPv6 address in brackets)."""
        host = f"[{self.probe}]" if ":" in self.probe else self.probe
        return f"rerun+http://{host}:{port}/proxy"

    def warning(self, port: int) -> str:
        """What stderr says of an exposed server ("" for loopback)."""
        if not self.exposed:
            return ""
        return (f"warning: --bind {self.bind} lets other hosts reach rerun's gRPC server on "
                f"port {port}, which has no authentication: anyone who reaches it can read the "
                f"recording and write into it. For a viewer elsewhere prefer the default "
                f"127.0.0.1 and an SSH tunnel (ssh -L {port}:127.0.0.1:{port} THIS-HOST).")


def bind_address(text: str) -> BindAddress:
    """Check `text` (an IP address) as a bind address of this host; BindError if it is not."""
    try:
        address = ipaddress.ip_address(text)
    except ValueError:
        raise BindError(f"--bind: expected an IP address (127.0.0.1, 0.0.0.0, ::, or one of "
                        f"this host's), got {text!r}") from None
    if str(address) in _WILDCARD_PROBE:
        return BindAddress(text, _WILDCARD_PROBE[str(address)], exposed=True)
    why = _not_own(address)
    if why:
        raise BindError(f"--bind: {text}: {why}; give one of this host's addresses (`ip "
                        f"address` lists them), 127.0.0.1 (this host only) or 0.0.0.0 (every "
                        f"interface)")
    return BindAddress(text, text, exposed=not address.is_loopback)


def _not_own(address: ipaddress.IPv4Address | ipaddress.IPv6Address) -> str:
    """Why `address` is not known to be one of this host's ("" if it is: loopback, or the kernel
    lets a socket bind it, which it does not for another host's address unless non-local binds
    are allowed, Linux `ip_nonlocal_bind`; then only loopback counts)."""
    if address.is_loopback:
        return ""
    flag = _NONLOCAL_BIND[address.version]
    if flag.exists() and flag.read_text().strip() != "0":
        return (f"this host lets any address be bound (net.ipv{address.version}."
                f"ip_nonlocal_bind = 1), so rig cannot tell it is one of this host's")
    family = socket.AF_INET6 if address.version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind((str(address), 0))
        except OSError as exc:
            return f"not an address of this host ({exc.strerror})"
    return ""
