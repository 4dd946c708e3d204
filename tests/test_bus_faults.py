"""Bus faults declared as data: statistics, reproducibility from the seed, independence of random streams, counters
that equal what a receiver saw, and clear errors for bad specifications."""
from __future__ import annotations

import math

import can
import pytest

from harness.bus.faults import BUS_FAULT_KINDS, BusFaultError, build_bus_faults
from harness.bus.network import LockstepNetwork
from harness.bus.vtime import virtual_ns_of

MS = 1_000_000
IDS = {"Sensors": 0x200, "Commands": 0x100}
NODES = {"plant", "dut"}


def run(specs, seed=5, frames=2000, ids=(0x200,), period_ns=MS):
    """The plant sends `frames` frames per id (payload = sequence number); returns (sent, received, faults)."""
    faults = build_bus_faults(specs, IDS, NODES, seed)
    network = LockstepNetwork(send_faults=faults.send, wire_faults=faults.wire, floods=faults.floods)
    plant, dut = network.attach("plant"), network.attach("dut")
    sent = []
    for n in range(frames):
        network.advance(n * period_ns)
        for can_id in ids:
            message = can.Message(arbitration_id=can_id, is_extended_id=False,
                                  data=n.to_bytes(4, "little") + bytes([can_id & 0xFF, 1, 2, 3]))
            plant.send(message)
            sent.append(message)
    network.advance((frames + 50) * period_ns)
    return sent, dut.drain(), faults


def sequence(message: can.Message) -> int:
    return int.from_bytes(message.data[:4], "little")


def test_drop_probability_within_three_sigma():
    sent, received, faults = run([{"kind": "drop", "message": "Sensors", "probability": 0.1}], frames=10_000)
    dropped = len(sent) - len(received)
    sigma = math.sqrt(10_000 * 0.1 * 0.9)
    assert abs(dropped - 1000) <= 3 * sigma
    assert faults.send[0].counts == {"matched": 10_000, "dropped": dropped}


def test_drop_bursts_take_consecutive_frames():
    sent, received, faults = run([{"kind": "drop", "message": "Sensors", "probability": 0.01, "burst": 5}],
                                 frames=5000)
    got = {sequence(m) for m in received}
    lost = sorted(set(range(5000)) - got)
    runs, current = [], [lost[0]]
    for value in lost[1:]:
        if value == current[-1] + 1:
            current.append(value)
        else:
            runs.append(current)
            current = [value]
    runs.append(current)
    assert all(len(r) % 5 == 0 for r in runs) and faults.send[0].counts["dropped"] == len(lost)


@pytest.mark.parametrize("spec", [
    {"kind": "drop", "message": "Sensors", "probability": 0.3},
    {"kind": "delay", "message": "Sensors", "delay": 0.0002, "jitter": 0.0005},
    {"kind": "reorder", "message": "Sensors", "probability": 0.2},
    {"kind": "corrupt", "message": "Sensors", "probability": 0.2, "bits": 2},
    {"kind": "bit_errors", "node": "plant", "rate": 0.002},
])
def test_each_fault_reproduces_from_its_seed(spec):
    first = run([dict(spec)], seed=9, frames=800)
    again = run([dict(spec)], seed=9, frames=800)
    other = run([dict(spec)], seed=10, frames=800)
    key = lambda result: [(m.timestamp, bytes(m.data)) for m in result[1]]  # noqa: E731
    assert key(first) == key(again)
    assert first[2].all[0].counts == again[2].all[0].counts
    assert key(first) != key(other)


def test_adding_a_fault_leaves_other_streams_alone():
    alone = run([{"kind": "drop", "message": "Sensors", "probability": 0.2}], ids=(0x200, 0x100), frames=1000)
    both = run([{"kind": "drop", "message": "Sensors", "probability": 0.2},
                {"kind": "corrupt", "message": "Commands", "probability": 0.5}], ids=(0x200, 0x100), frames=1000)
    sensors = lambda result: [sequence(m) for m in result[1] if m.arbitration_id == 0x200]  # noqa: E731
    assert sensors(alone) == sensors(both)


def test_corruption_passes_the_bus_and_counts_what_the_receiver_sees():
    sent, received, faults = run([{"kind": "corrupt", "message": "Sensors", "probability": 0.25}], frames=2000)
    assert len(received) == len(sent)
    differing = sum(bytes(a.data) != bytes(b.data) for a, b in zip(sent, received))
    assert differing == faults.send[0].counts["corrupted"] > 0
    assert all(bin(int.from_bytes(bytes(a.data), "little") ^ int.from_bytes(bytes(b.data), "little")).count("1") == 1
               for a, b in zip(sent, received) if a.data != b.data)


def test_delay_and_jitter_shift_delivery():
    base = run([], frames=500)
    delayed = run([{"kind": "delay", "message": "Sensors", "delay": 0.0003, "jitter": 0.0002}], frames=500)
    shifts = [virtual_ns_of(b.timestamp) - virtual_ns_of(a.timestamp) for a, b in zip(base[1], delayed[1])]
    assert all(300_000 - 1000 <= s <= 500_000 + 1000 for s in shifts)
    assert max(shifts) - min(shifts) > 100_000
    assert delayed[2].send[0].counts["delayed"] == 500


def test_reorder_swaps_pairs():
    sent, received, faults = run([{"kind": "reorder", "message": "Sensors", "probability": 0.1}], frames=2000)
    order = [sequence(m) for m in received]
    swaps = sum(1 for a, b in zip(order, order[1:]) if b < a)
    assert sorted(order) == list(range(2000)) or len(order) == 1999  # a frame may still be held at the end
    assert swaps == faults.send[0].counts["reordered"] > 100


def test_frozen_repeats_the_first_payload_in_the_window():
    sent, received, faults = run([{"kind": "frozen", "message": "Sensors", "start": 0.1, "end": 0.2}], frames=300)
    assert len(received) == 300
    frozen = received[100:200]   # the frames sent in [0.1 s, 0.2 s)
    assert {bytes(m.data) for m in frozen} == {bytes(sent[100].data)}
    assert sequence(received[99]) == 99 and sequence(received[200]) == 200
    assert faults.send[0].counts["frozen"] == 100
    assert sequence(received[250]) == 250


def test_frozen_keeps_one_payload_per_id_and_format():
    """A node's frozen frames: an FD and a classic frame of one id keep a payload each (found by the compiled bus's
    hypothesis test: a 12-byte FD payload frozen onto a classic frame had no length on the wire)."""
    faults = build_bus_faults([{"kind": "frozen", "node": "plant", "start": 0.0}], IDS, NODES, 5)
    network = LockstepNetwork(send_faults=faults.send, wire_faults=faults.wire, floods=faults.floods)
    plant, dut = network.attach("plant"), network.attach("dut")
    frames = [can.Message(arbitration_id=1, is_extended_id=False, is_fd=True, data=bytes(range(12))),
              can.Message(arbitration_id=1, is_extended_id=False, data=b""),
              can.Message(arbitration_id=1, is_extended_id=False, is_fd=True, data=bytes(12)),
              can.Message(arbitration_id=1, is_extended_id=False, data=b"\x07")]
    for n, message in enumerate(frames):
        network.advance(n * MS)
        plant.send(message)
    network.advance(10 * MS)
    received = [(m.is_fd, bytes(m.data)) for m in dut.drain()]
    assert received == [(True, bytes(range(12))), (False, b""), (True, bytes(range(12))), (False, b"")]


def test_silence_of_a_node():
    sent, received, faults = run([{"kind": "silence", "node": "plant", "start": 0.05, "end": 0.15}], frames=300)
    assert len(received) == 200 and faults.send[0].counts["silenced"] == 100
    assert not [m for m in received if 50 <= sequence(m) < 150]


def test_bit_errors_cause_retransmissions_not_loss():
    sent, received, faults = run([{"kind": "bit_errors", "node": "plant", "rate": 1e-3}], frames=3000)
    assert [sequence(m) for m in received] == list(range(3000))
    errors = faults.wire[0].counts["errors"]
    frame_error_probability = 1 - (1 - 1e-3) ** 120
    assert abs(errors - 3000 * frame_error_probability / (1 - frame_error_probability)) < 80


@pytest.mark.parametrize("spec,fragment", [
    ({"kind": "melt", "message": "Sensors"}, "kind 'melt'"),
    ({"kind": "drop"}, "exactly one of message or node"),
    ({"kind": "drop", "message": "Nope"}, "message 'Nope'"),
    ({"kind": "drop", "node": "ghost"}, "node 'ghost'"),
    ({"kind": "drop", "message": "Sensors", "probability": 1.5}, "probability = 1.5"),
    ({"kind": "drop", "message": "Sensors", "burst": 0}, "burst"),
    ({"kind": "delay", "message": "Sensors", "delay": -1}, "delay = -1"),
    ({"kind": "drop", "message": "Sensors", "speed": 3}, "unknown parameter(s) speed"),
    ({"kind": "drop", "message": "Sensors", "start": 2.0, "end": 1.0}, "end 1.0 must come after start 2.0"),
    ({"kind": "babbling"}, "babbling needs node"),
])
def test_bad_fault_specs_are_named(spec, fragment):
    with pytest.raises(BusFaultError, match=None) as error:
        build_bus_faults([spec], IDS, NODES, 1)
    assert fragment in str(error.value)


def test_every_kind_is_registered():
    assert set(BUS_FAULT_KINDS) == {"drop", "delay", "reorder", "corrupt", "frozen", "silence", "bit_errors",
                                    "babbling"}
