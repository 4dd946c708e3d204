"""SYNC and heartbeat conventions: exact virtual time, the echoed counter, time conversions, the Version frame, and
a DUT process's side: the announcement until its first SYNC, the SYNC handed over before the step's frames."""

import datetime
import threading
import time
import uuid

import can
import pytest

from buscontract.codec import SignalRangeError, codecs_for
from buscontract.contract import load_database
from buscontract.sync import (EPOCH_UNIX_NS, DutVersion, Heartbeat, JoinTimeout, Sync, SyncConvention, SyncSender,
                              ns_to_seconds, ns_to_unix, receive_all, run_on_sync, seconds_to_ns)

CONVENTION = SyncConvention.for_robot("tendril")
TWENTY_FIVE_YEARS_NS = 788_918_400_000_000_123


@pytest.mark.parametrize("time_ns", [0, 1_000_000, 1_500_000_001, TWENTY_FIVE_YEARS_NS, 2**60 - 2])
def test_sync_time_is_exact_to_the_ns(time_ns):
    data = CONVENTION.encode_sync(9, time_ns)
    assert CONVENTION.decode_sync(data) == Sync(9, time_ns)
    message = load_database("tendril").get_message_by_name("Sync")
    raw = message.decode(data, scaling=False)
    assert raw == {"SyncCounter": 9, "SyncTime": time_ns}


def test_sync_time_beyond_60_bits_is_refused():
    with pytest.raises(SignalRangeError, match=r"Sync\.SyncTime"):
        CONVENTION.encode_sync(0, 2**60)


def test_the_epoch_is_2000_01_01_utc():
    epoch = datetime.datetime(2000, 1, 1, tzinfo=datetime.timezone.utc)
    assert EPOCH_UNIX_NS == round(epoch.timestamp()) * 10**9
    assert ns_to_unix(1_500_000_000) == epoch.timestamp() + 1.5


def test_seconds_and_ns():
    assert seconds_to_ns(0.001) == 1_000_000 and seconds_to_ns(1.5) == 1_500_000_000
    assert seconds_to_ns(0.1) * 3 == seconds_to_ns(0.3)
    assert ns_to_seconds(1_500_000_000) == 1.5


def test_heartbeat_echoes_the_sync_counter():
    sender = SyncSender(CONVENTION, counter=15)
    first, first_frame = sender.frame(0)
    second, _ = sender.frame(1_000_000)
    assert (first.counter, second.counter) == (15, 0)
    assert CONVENTION.decode_sync(first_frame) == first
    reply = CONVENTION.decode_heartbeat(CONVENTION.encode_heartbeat(Heartbeat(15, enabled=True)))
    assert reply == Heartbeat(15, ready=True, enabled=True, fault=False, overrun=False)
    assert reply.answers(first) and not reply.answers(second)


def test_heartbeat_bits_land_on_their_signals():
    data = CONVENTION.encode_heartbeat(Heartbeat(5, ready=False, enabled=True, fault=True, overrun=False))
    assert codecs_for("tendril")["Heartbeat"].decode_dict(data) == {
        "HeartbeatSyncCounter": 5, "HeartbeatReady": 0, "HeartbeatEnabled": 1, "HeartbeatFault": 1,
        "HeartbeatOverrun": 0,
    }


def test_the_version_frame_round_trips_and_says_when_the_contract_is_not_available():
    version = DutVersion((1, 1), (0, 4, 2), 0xABC123)
    assert CONVENTION.decode_version(CONVENTION.encode_version(version)) == version
    assert version.software_text == "0.4.2+abc123" and version.contract_text == "1.1"
    unknown = CONVENTION.decode_version(CONVENTION.encode_version(DutVersion(None, (1, 0, 0))))
    assert unknown.contract is None and unknown.software_text == "1.0.0"


def test_the_announcement_is_a_heartbeat_that_closes_no_step_and_the_version():
    class Node:
        version = (2, 3, 4)

    (heartbeat_id, heartbeat), (version_id, version) = CONVENTION.announcement(Node())
    assert heartbeat_id == CONVENTION.heartbeat.frame_id and version_id == CONVENTION.version.frame_id
    assert not CONVENTION.decode_heartbeat(heartbeat).answers(Sync(0, 0))
    assert CONVENTION.decode_version(version) == DutVersion(CONVENTION.contract_version, (2, 3, 4))


class _Recording:
    """A node that keeps, per step, the ids of the frames it was handed (in their order)."""

    version = (1, 0, 0)

    def __init__(self, bus):
        self.bus, self.steps = bus, []

    def step(self, now_ns: int) -> None:
        self.steps.append((now_ns, [m.arbitration_id for m in receive_all(self.bus)]))


def test_a_dut_process_announces_until_its_first_sync_then_gets_the_sync_before_the_steps_frames():
    """The rig sends a step's frames, then SYNC; the node is handed SYNC first, then the frames. The announcements
    repeat until that SYNC (here for longer than the idle timeout, which counts from the first SYNC only)."""
    channel = f"sync-test-{uuid.uuid4()}"
    dut_bus = can.Bus(interface="virtual", channel=channel)
    rig = can.Bus(interface="virtual", channel=channel)
    nodes, steps = [], []
    dut = threading.Thread(target=lambda: steps.append(run_on_sync(
        lambda stepper: nodes.append(_Recording(stepper)) or nodes[-1], dut_bus, "tendril", 500_000,
        idle_timeout=0.1, join_timeout=30.0)))
    dut.start()
    try:
        versions, deadline = 0, time.monotonic() + 30.0
        while versions < 3 and time.monotonic() < deadline:        # three announcements: 0.2 s or more
            message = rig.recv(1.0)
            versions += message is not None and message.arbitration_id == CONVENTION.version.frame_id
        assert versions == 3
        codecs = codecs_for("tendril")
        lengths, tensions = codecs["TendonLengths"], codecs["TendonTensions"]
        for frame_id in (lengths.frame_id, tensions.frame_id):
            rig.send(can.Message(arbitration_id=frame_id, data=bytes(8), is_extended_id=False))
        rig.send(can.Message(arbitration_id=CONVENTION.sync.frame_id, data=CONVENTION.encode_sync(0, 7_000_000),
                             is_extended_id=False))
        dut.join(timeout=30)
    finally:
        dut_bus.shutdown()
    assert steps == [1]
    assert nodes[0].steps == [(7_500_000, [CONVENTION.sync.frame_id, lengths.frame_id, tensions.frame_id])]
    while (message := rig.recv(0.0)) is not None:     # what the DUT sent before it saw SYNC: announcements only
        assert message.arbitration_id in (CONVENTION.heartbeat.frame_id, CONVENTION.version.frame_id)
    rig.shutdown()


def test_a_dut_process_gives_up_when_no_rig_comes():
    channel = f"sync-test-{uuid.uuid4()}"
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        with pytest.raises(JoinTimeout, match="no SYNC within 0.2 s"):
            run_on_sync(_Recording, bus, "tendril", 500_000, idle_timeout=10.0, join_timeout=0.2)
    finally:
        bus.shutdown()


def test_the_dut_command_line_exits_1_naming_the_bus_when_no_rig_comes(capsys):
    from contact.continuum import main
    from harness.hub import Hub

    with Hub(port=0) as hub:
        spec = f"hub:127.0.0.1:{hub.port}"
        assert main(["--bus", spec, "--join-timeout", "0.3"]) == 1
    assert f"{spec}: no SYNC within 0.3 s" in capsys.readouterr().err
