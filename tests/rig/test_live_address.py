"""rig.live.address and the hub's --bind: rig connects only to this host, refuses a bind address
that is not this host's before any connection, and warns once for a hub other hosts can reach."""

from __future__ import annotations

import ipaddress
import json
import shutil
import socket
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rig.cli.app import app
from rig.live import address as address_module
from rig.live.address import BindError, bind_address
from rig.live.hub import HubOptions, LiveHub, free_port

ELSEWHERE = "198.51.100.7"  # TEST-NET-2 (RFC 5737): no host's address, unless this one's


def _own_addresses() -> set[str]:
    """This host's addresses as `ip address` lists them (empty without iproute2)."""
    if shutil.which("ip") is None:
        return set()
    shown = subprocess.run(["ip", "-j", "address"], capture_output=True, text=True, check=True)
    return {a["local"] for i in json.loads(shown.stdout) for a in i.get("addr_info", [])}


@pytest.fixture
def connects(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every host an IP socket of this process connects to; a connection to one that is not
    loopback is refused here, so that even a failing test never connects out."""
    seen: list[str] = []
    real_connect, real_connect_ex = socket.socket.connect, socket.socket.connect_ex

    def guard(sock: socket.socket, where) -> None:
        if sock.family in (socket.AF_INET, socket.AF_INET6):
            seen.append(where[0])
            if not ipaddress.ip_address(where[0].split("%")[0]).is_loopback:
                raise ConnectionRefusedError(f"test: no connection to {where[0]}")

    def connect(sock: socket.socket, where) -> None:
        guard(sock, where)
        real_connect(sock, where)

    def connect_ex(sock: socket.socket, where) -> int:
        guard(sock, where)
        return real_connect_ex(sock, where)

    monkeypatch.setattr(socket.socket, "connect", connect)
    monkeypatch.setattr(socket.socket, "connect_ex", connect_ex)
    return seen


def test_rig_acquire_refuses_a_bind_address_not_of_this_host_without_connecting(
        sim_campaign, tmp_path: Path, connects: list[str]) -> None:
    if ELSEWHERE in _own_addresses():
        pytest.skip(f"{ELSEWHERE} is this host's")
    campaign = sim_campaign("bind", seed=1)
    result = CliRunner().invoke(app, ["acquire", str(campaign), "--yes", "--no-view", "--serve",
                                      "--bind", ELSEWHERE, "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    assert f"error: --bind: {ELSEWHERE}: not an address of this host" in result.output
    assert connects == []  # refused before any connection, even to loopback
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("text", "match"), [
    ("localhost", "--bind: expected an IP address (127.0.0.1, 0.0.0.0, ::, or one of this "
                  "host's), got 'localhost'"),
    ("example.org", "got 'example.org'"),
    ("", "got ''"),
])
def test_a_bind_address_that_is_not_an_ip_address_is_refused(text: str, match: str,
                                                              connects: list[str]) -> None:
    with pytest.raises(BindError) as refused:
        LiveHub(HubOptions(rrd=Path("x.rrd"), bind=text))
    assert match in str(refused.value)
    assert connects == []


@pytest.mark.parametrize(("text", "probe", "exposed"), [
    ("127.0.0.1", "127.0.0.1", False),
    ("127.0.0.2", "127.0.0.2", False),
    ("::1", "::1", False),
    ("0.0.0.0", "127.0.0.1", True),
    ("::", "::1", True),
])
def test_the_wildcard_addresses_are_probed_on_loopback(text: str, probe: str,
                                                       exposed: bool) -> None:
    address = bind_address(text)
    assert (address.bind, address.probe, address.exposed) == (text, probe, exposed)
    assert bool(address.warning(9876)) is exposed


def test_an_address_of_this_host_is_served_and_probed_on_itself() -> None:
    own = sorted(a for a in _own_addresses() if not ipaddress.ip_address(a).is_loopback
                 and not ipaddress.ip_address(a).is_link_local)
    if not own:
        pytest.skip("no address but loopback here")
    address = bind_address(own[0])
    assert (address.probe, address.exposed) == (own[0], True)


def test_where_any_address_can_be_bound_only_loopback_counts_as_this_host_s(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    flag = tmp_path / "ip_nonlocal_bind"
    flag.write_text("1\n")
    monkeypatch.setattr(address_module, "_NONLOCAL_BIND", {4: flag, 6: flag})
    with pytest.raises(BindError, match=rf"--bind: {ELSEWHERE}: this host lets any address be "
                                        r"bound \(net\.ipv4\.ip_nonlocal_bind = 1\)"):
        bind_address(ELSEWHERE)
    assert bind_address("127.0.0.1").probe == "127.0.0.1"


class _Started:
    """A stand-in for a rerun process: started, already gone at close."""

    returncode = 0

    def poll(self) -> int:
        return 0


@pytest.mark.parametrize("options", [
    {"serve": True, "view": True},
    {"rrd": "live.rrd"},
    {"view": True},
])
@pytest.mark.parametrize("bind", ["0.0.0.0", "::"])
def test_a_hub_other_hosts_can_reach_is_warned_once_and_probed_on_loopback(
        bind: str, options: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str], connects: list[str]) -> None:
    spawned: list[list[str]] = []
    monkeypatch.setattr(LiveHub, "_spawn", staticmethod(
        lambda args, detach: spawned.append(args) or _Started()))
    monkeypatch.setattr(LiveHub, "_wait_listening", lambda self, what: None)
    if "rrd" in options:
        options = {"rrd": tmp_path / options["rrd"]}
    port = free_port()
    with LiveHub(HubOptions(bind=bind, port=port, **options)) as hub:
        target = hub.start("x")
    assert target is not None
    loopback = "127.0.0.1" if bind == "0.0.0.0" else "::1"
    assert target.url == f"rerun+http://{'[::1]' if bind == '::' else loopback}:{port}/proxy"
    (args,) = [a for a in spawned if "--bind" in a]  # the hub; a viewer connects to it
    assert args[args.index("--bind") + 1] == bind
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert warnings == [f"warning: --bind {bind} lets other hosts reach rerun's gRPC server on "
                        f"port {port}, which has no authentication: anyone who reaches it can "
                        f"read the recording and write into it. For a viewer elsewhere prefer "
                        f"the default 127.0.0.1 and an SSH tunnel (ssh -L {port}:127.0.0.1:{port}"
                        f" THIS-HOST)."]
    assert connects and set(connects) == {loopback}


def test_a_loopback_hub_is_not_warned(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(LiveHub, "_spawn", staticmethod(lambda args, detach: _Started()))
    monkeypatch.setattr(LiveHub, "_wait_listening", lambda self, what: None)
    with LiveHub(HubOptions(serve=True, port=free_port())) as hub:
        hub.start("x")
    assert capsys.readouterr().err == ""
