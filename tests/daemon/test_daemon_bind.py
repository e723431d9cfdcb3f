"""``mesh.interface`` reaches the beacon socket (SO_BINDTODEVICE), and a failed bind names the
address, the port and the interface."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from manetd.daemon.config import DaemonConfig
from manetd.daemon.wiring import build_parts
from manetd.net.beacons import BeaconCodec
from manetd.net.beacons_verify import BeaconVerifier
from manetd.net.link import UdpLink
from manetd.testing.daemon_harness import free_udp_port
from manetd.yamlconf import build

from .daemon_fakes import config_data

KEY = b"t" * 32
ROSTER = {"r1": "127.0.0.1", "r2": "127.0.0.2"}


def _link(bind: tuple[str, int], interface: str | None) -> UdpLink:
    return UdpLink(BeaconCodec(KEY, "r1"), BeaconVerifier(KEY, ROSTER, self_id="r1"), ROSTER, 0, bind,
                   interface=interface)


def _bound_device(link: UdpLink) -> bytes:
    endpoint = link._endpoint
    assert endpoint is not None and endpoint.transport is not None
    sock = endpoint.transport.get_extra_info("socket")
    return bytes(sock.getsockopt(socket.SOL_SOCKET, socket.SO_BINDTODEVICE, 16)).rstrip(b"\0")


async def test_the_daemon_binds_its_beacon_socket_to_mesh_interface(tmp_path: Path) -> None:
    key = tmp_path / "team.key"
    key.write_bytes(bytes(range(32)))
    key.chmod(0o600)
    data = config_data(tmp_path, beacons={"key_file": str(key), "port": free_udp_port("127.0.0.3")})
    cfg = build(DaemonConfig, data, "test.yaml")
    assert cfg.mesh.interface == "lo"
    link = build_parts(cfg).link
    assert isinstance(link, UdpLink)
    await link.open()
    try:
        assert _bound_device(link) == b"lo"
    finally:
        await link.close()


async def test_broadcast_beacons_bind_every_address_on_the_interface(tmp_path: Path) -> None:
    # a socket bound to the roster (unicast) address would hear no broadcast: 0.0.0.0 at
    # the beacon port, on mesh.interface, allowed to broadcast, its own address noted
    key = tmp_path / "team.key"
    key.write_bytes(bytes(range(32)))
    key.chmod(0o600)
    port = free_udp_port("0.0.0.0")
    data = config_data(tmp_path, beacons={"key_file": str(key), "port": port, "delivery": "broadcast"})
    cfg = build(DaemonConfig, data, "test.yaml")
    assert cfg.beacon_bind == ("0.0.0.0", port)
    link = build_parts(cfg).link
    assert isinstance(link, UdpLink) and link.broadcast == "127.0.0.3"
    await link.open()
    try:
        assert _bound_device(link) == b"lo" and link.local_address == ("0.0.0.0", port)
        assert link._endpoint is not None and link._endpoint.transport is not None
        sock = link._endpoint.transport.get_extra_info("socket")
        assert sock.getsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST) == 1
    finally:
        await link.close()
    unicast = build(DaemonConfig, config_data(tmp_path, beacons={"key_file": str(key)}), "test.yaml")
    assert unicast.beacon_bind == ("127.0.0.3", 7070)
    assert build_parts(unicast).link.broadcast is None  # type: ignore[attr-defined]


@pytest.mark.parametrize(("bind", "interface", "says"), [
    (("127.0.0.1", 0), "nosuchif0", "cannot bind the beacon socket to UDP 127.0.0.1:0 on interface "
                                    "nosuchif0: No such device (no such interface (mesh.interface))"),
    (("192.0.2.77", 0), "lo", "cannot bind the beacon socket to UDP 192.0.2.77:0 on interface lo: "
                              "Cannot assign requested address (the address is not on this machine"),
    (("192.0.2.77", 0), None, "cannot bind the beacon socket to UDP 192.0.2.77:0: Cannot assign"),
])
async def test_a_failed_bind_names_address_port_and_interface(
        bind: tuple[str, int], interface: str | None, says: str) -> None:
    link = _link(bind, interface)
    with pytest.raises(OSError) as info:
        await link.open()
    assert says in str(info.value)
    assert link._endpoint is None and link.arrived is None
