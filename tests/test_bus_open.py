"""One setting swaps the bus: python-can's `virtual`, a SocketCAN `vcan0` where the machine has one, the hub (the
`righub` client), a live lockstep network by name (the `riglockstep` interface), and clear errors for what cannot
be opened."""
from __future__ import annotations

import socket

import can
import pytest

from buscontract.busspec import BusOpenError, open_bus
from buscontract.hubclient import HubBus
from harness.bus import registry
from harness.bus.network import LockstepNetwork
from harness.bus.plugin import RigLockstepBus
from harness.hub import Hub

MS = 1_000_000


def exchange(a: can.BusABC, b: can.BusABC, advance=None) -> can.Message | None:
    a.send(can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False))
    if advance:
        advance()
    return b.recv(1.0)


# --- riglockstep ------------------------------------------------------------------------------------------------
def test_riglockstep_attaches_to_a_named_network():
    network = LockstepNetwork(bitrate=1_000_000, data_bitrate=5_000_000, name="test-riglockstep")
    try:
        dut = can.Bus(interface="riglockstep", channel="test-riglockstep", node="dut")
        rig = network.attach("rig")
        assert isinstance(dut, RigLockstepBus) and "dut" in network.nodes
        assert str(dut) == "riglockstep:test-riglockstep/dut"
        received = exchange(rig, dut, advance=lambda: network.advance(1 * MS))
        assert received is not None and bytes(received.data) == b"\x01\x02"
        dut.send(can.Message(arbitration_id=0x200, data=bytes(range(64)), is_fd=True, bitrate_switch=True,
                             is_extended_id=False))
        network.advance(2 * MS)
        (got,) = rig.drain()
        assert got.is_fd and got.bitrate_switch and bytes(got.data) == bytes(range(64))
        second = can.Bus(interface="riglockstep", channel="test-riglockstep")        # a free name is chosen
        assert second.channel_info == "riglockstep:test-riglockstep/node1"
        second.shutdown()
        assert "node1" not in network.nodes
    finally:
        network.close()
    assert dut._is_shutdown                                     # the network's close shuts its endpoints
    assert "test-riglockstep" not in registry.names()


def test_riglockstep_errors_are_clear():
    with pytest.raises(can.CanInitializationError, match="no live lockstep network named 'nosuchnet'"):
        can.Bus(interface="riglockstep", channel="nosuchnet")
    network = LockstepNetwork(bitrate=500_000, name="test-errors")
    try:
        with pytest.raises(ValueError, match="already exists"):
            LockstepNetwork(name="test-errors")
        with pytest.raises(can.CanInitializationError, match="runs at bitrate=500000, not 1000000"):
            can.Bus(interface="riglockstep", channel="test-errors", bitrate=1_000_000)
        network.attach("dut")
        with pytest.raises(can.CanInitializationError, match="'dut' is already attached"):
            can.Bus(interface="riglockstep", channel="test-errors", node="dut")
    finally:
        network.close()
    with pytest.raises(can.CanInitializationError, match="no live lockstep network named 'test-errors'"):
        can.Bus(interface="riglockstep", channel="test-errors")


def test_a_riglockstep_spec_opens_through_the_contract():
    """The contract's open_bus knows nothing of the rig: python-can finds the interface by its entry point."""
    network = LockstepNetwork(name="test-spec")
    try:
        dut = open_bus("riglockstep:test-spec", "dut")
        rig = network.attach("rig")
        assert exchange(dut, rig, advance=lambda: network.advance(1 * MS)) is not None
    finally:
        network.close()


# --- python-can interfaces and the hub --------------------------------------------------------------------------
def test_python_can_virtual_interface_is_selectable():
    a, b = open_bus("virtual:rig-test-channel", "a"), open_bus("virtual:rig-test-channel", "b")
    try:
        received = exchange(a, b)
        assert received is not None and received.arbitration_id == 0x123
    finally:
        a.shutdown()
        b.shutdown()


def test_a_hub_spec_opens_the_righub_client_on_its_channel():
    with Hub() as hub:
        main = open_bus(f"hub:127.0.0.1:{hub.port}", "rig")
        diag = open_bus(f"hub:127.0.0.1:{hub.port}/diag?fd=1&data_bitrate=2000000", "dut")
        other = open_bus(f"hub:127.0.0.1:{hub.port}/diag?fd=1", "rig")
        try:
            assert isinstance(main, HubBus) and (main.channel, main.fd) == ("can0", False)
            assert (diag.channel, diag.fd, diag.data_bitrate) == ("diag", True, 2_000_000)
            assert exchange(diag, other) is not None
            assert main.recv(0.05) is None                                  # another channel
            clients = hub.stats()["clients"]
            assert [(c["bus"], c["fd"]) for c in clients.values()] == [("can0", False), ("diag", True),
                                                                       ("diag", True)]
        finally:
            for bus in (main, diag, other):
                bus.shutdown()


def _has_vcan0() -> bool:
    try:
        with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as s:
            s.bind(("vcan0",))
        return True
    except (AttributeError, OSError):
        return False


@pytest.mark.skipif(not _has_vcan0(), reason="no SocketCAN vcan0 on this machine")
def test_socketcan_vcan0_works_unchanged():
    a, b = open_bus("socketcan:vcan0", "a"), open_bus("socketcan:vcan0", "b")
    try:
        assert exchange(a, b) is not None
    finally:
        a.shutdown()
        b.shutdown()


def test_errors_name_the_spec():
    with pytest.raises(BusOpenError, match="lockstep"):
        open_bus("lockstep", "a")
    with pytest.raises(BusOpenError, match="hub:127.0.0.1:9.*no hub listens"):
        open_bus("hub:127.0.0.1:9", "a")  # nothing listens on the discard port
    with pytest.raises(ValueError, match="nosuchinterface"):
        open_bus("nosuchinterface:can0", "a")
    with pytest.raises(BusOpenError, match="riglockstep:nosuchnet.*no live lockstep network"):
        open_bus("riglockstep:nosuchnet", "a")
