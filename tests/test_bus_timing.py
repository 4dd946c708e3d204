"""The lockstep bus's timing model: textbook frame lengths and transmission times, arbitration by id, bus load,
overload as growing latency, and a babbling node starving the others."""
from __future__ import annotations

import can
import pytest

from can_wire_oracle import frame_bits as oracle_frame_bits
from harness.bus.faults import build_bus_faults
from harness.bus.network import LockstepNetwork
from harness.bus.timing import FrameTiming
from harness.bus.vtime import virtual_ns_of

MS = 1_000_000


def frame(can_id: int, data: bytes, extended: bool = False) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=extended)


KNOWN_FRAMES = [
    (0x000, bytes(8), False), (0x7FF, bytes([0xFF] * 8), False), (0x555, bytes([0x55] * 8), False),
    (0x123, bytes([0x12, 0x34, 0x56, 0x78]), False), (0x7E8, b"", False), (0x0F0, bytes([0x0F, 0xF0] * 4), False),
    (0x18DAF110, bytes(8), True), (0x1ABCDE0F, bytes([0xA5] * 3), True),
]


@pytest.mark.parametrize("can_id,data,extended", KNOWN_FRAMES)
def test_exact_frame_length_matches_bitwise_oracle(can_id, data, extended):
    timing = FrameTiming(1_000_000)
    assert timing.bits(frame(can_id, data, extended)) == oracle_frame_bits(can_id, data, extended)


def test_textbook_bounds_classic_frames():
    """111 bits unstuffed / 135 worst case for an 8-byte 11-bit frame; 131 / 160 for 29-bit (intermission in)."""
    worst = FrameTiming(1_000_000, exact=False)
    assert worst.bits(frame(0x123, bytes(8))) == 135
    assert worst.bits(frame(0x123, bytes(8), True)) == 160
    exact = FrameTiming(1_000_000)
    for can_id, data, extended in KNOWN_FRAMES:
        n = len(data)
        unstuffed = (111 if not extended else 131) - 8 * (8 - n)
        assert unstuffed <= exact.bits(frame(can_id, data, extended)) <= worst.bits(frame(can_id, data, extended))


@pytest.mark.parametrize("bitrate", [1_000_000, 500_000])
def test_delivery_time_is_frame_length_at_bitrate(bitrate):
    network = LockstepNetwork(bitrate=bitrate)
    sender, receiver = network.attach("sender"), network.attach("receiver")
    sender.send(frame(0x000, bytes(8)))
    network.advance(5 * MS)
    (received,) = receiver.drain()
    bits_without_intermission = oracle_frame_bits(0x000, bytes(8)) - 3
    assert virtual_ns_of(received.timestamp) == round(bits_without_intermission * 1e9 / bitrate)


def test_frame_in_flight_is_not_delivered_early():
    network = LockstepNetwork()
    sender, receiver = network.attach("sender"), network.attach("receiver")
    sender.send(frame(0x100, bytes(8)))
    network.advance(50_000)   # 50 us: the frame needs > 100 us
    assert receiver.drain() == []
    network.advance(1 * MS)
    assert len(receiver.drain()) == 1


def test_arbitration_order_is_by_id():
    network = LockstepNetwork()
    nodes = [network.attach(name) for name in ("a", "b", "c")]
    listener = network.attach("listener")
    for node, can_id in zip(nodes, (0x300, 0x100, 0x200)):
        node.send(frame(can_id, bytes(8)))
    nodes[0].send(frame(0x050, bytes(2)))
    network.advance(5 * MS)
    assert [m.arbitration_id for m in listener.drain()] == [0x050, 0x100, 0x200, 0x300]


def test_a_frame_ready_during_a_transmission_waits_for_the_bus():
    network = LockstepNetwork()
    low, high, listener = network.attach("low"), network.attach("high"), network.attach("listener")
    low.send(frame(0x700, bytes(8)))
    network.advance(10_000)        # 0x700 is on the wire
    high.send(frame(0x001, bytes(8)))
    network.advance(5 * MS)
    messages = listener.drain()
    assert [m.arbitration_id for m in messages] == [0x700, 0x001]
    first_end = virtual_ns_of(messages[0].timestamp)
    assert virtual_ns_of(messages[1].timestamp) == first_end + 3_000 + (oracle_frame_bits(0x001, bytes(8)) - 3) * 1000


def test_bus_load_of_a_periodic_set():
    """Four 8-byte frames every 1 ms: load = sum of their wire bits / 1000 bits."""
    network = LockstepNetwork()
    sender, _ = network.attach("sender"), network.attach("receiver")
    payloads = [(0x010, bytes(8)), (0x100, bytes([0xFF] * 8)), (0x200, bytes([0x5A] * 8)), (0x300, bytes(4))]
    for step in range(100):
        network.advance(step * MS)
        for can_id, data in payloads:
            sender.send(frame(can_id, data))
    network.advance(100 * MS)
    mean, peak = network.stats.load(100 * MS)
    expected = sum(oracle_frame_bits(i, d) - 3 for i, d in payloads) / 1000  # busy time excludes intermission
    assert mean == pytest.approx(expected, rel=1e-9)
    assert peak == pytest.approx(expected, rel=1e-9)


def test_overload_grows_latency_without_loss():
    """Ten 8-byte frames of one id per ms (≈ 1.2 ms of wire time per ms): latency grows steadily, nothing is
    lost, order is kept."""
    network = LockstepNetwork()
    sender, receiver = network.attach("sender"), network.attach("receiver")
    for step in range(20):
        network.advance(step * MS)
        for k in range(10):
            sender.send(frame(0x100, bytes([step, k, 0, 0, 0, 0, 0, 0])))
    network.advance(200 * MS)
    delivered = receiver.drain()
    assert [(m.data[0], m.data[1]) for m in delivered] == [(s, k) for s in range(20) for k in range(10)]
    latencies = network.stats.latencies_ns[0x100]
    first_of_batch = latencies[::10]
    assert all(later > earlier for earlier, later in zip(first_of_batch[1:], first_of_batch[2:]))
    assert latencies[-1] > 3 * MS > 10 * latencies[0]


def test_babbling_node_starves_higher_ids_by_the_window():
    """A babbler on id 0x001 from 10 ms to 30 ms: a 1 ms periodic victim (0x200) gets nothing through in the
    window; its queued frames all arrive right after the window closes."""
    faults = build_bus_faults([{"kind": "babbling", "node": "babbler", "start": 0.010, "end": 0.030}], {}, None, 1)
    network = LockstepNetwork(floods=faults.floods)
    victim, listener = network.attach("victim"), network.attach("listener")
    for step in range(50):
        network.advance(step * MS)
        victim.send(frame(0x200, bytes(8)))
    network.advance(60 * MS)
    victims = [virtual_ns_of(m.timestamp) for m in listener.drain() if m.arbitration_id == 0x200]
    assert len(victims) == 50
    in_window = [t for t in victims if 10 * MS + 200_000 < t < 30 * MS]
    assert in_window == []
    starved = [t for t in victims if 30 * MS <= t < 33 * MS]
    assert len(starved) >= 20   # the ~20 frames queued during the window drain back to back
    babble = faults.floods[0].counts["frames"]
    assert 20 * MS / 135_000 <= babble <= 20 * MS / 100_000 + 2
    assert network.stats.load(60 * MS)[1] > 0.85


def test_exact_frame_length_matches_oracle_on_random_frames():
    import random

    rng = random.Random(42)
    timing = FrameTiming(1_000_000)
    for _ in range(300):
        extended = rng.random() < 0.3
        can_id = rng.randrange(1 << (29 if extended else 11))
        data = rng.randbytes(rng.randrange(9))
        assert timing.bits(frame(can_id, data, extended)) == oracle_frame_bits(can_id, data, extended)


# --- CAN FD: the data phase at data_bitrate only with a bit-rate switch -----------------------------------------
from can_wire_oracle import fd_delivery_ns, fd_phase_bits  # noqa: E402

FD_FRAMES = [
    (0x000, bytes(64), False), (0x7FF, bytes([0xFF] * 64), False), (0x123, bytes(range(64)), False),
    (0x555, bytes([0x55] * 16), False), (0x0F0, bytes([0x0F, 0xF0] * 6), False), (0x7E8, b"", False),
    (0x100, bytes([0xA5] * 20), False), (0x18DAF110, bytes(range(48)), True), (0x1ABCDE0F, bytes([0x00] * 8), True),
]
RATES = [(1_000_000, 5_000_000), (1_000_000, 2_000_000), (500_000, 2_000_000)]


def fd(can_id: int, data: bytes, extended: bool = False, brs: bool = True) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=extended, is_fd=True, bitrate_switch=brs)


@pytest.mark.parametrize("brs", [True, False])
@pytest.mark.parametrize("can_id,data,extended", FD_FRAMES)
@pytest.mark.parametrize("bitrate,data_bitrate", RATES)
def test_fd_frame_time_matches_the_bitwise_oracle(can_id, data, extended, brs, bitrate, data_bitrate):
    timing = FrameTiming(bitrate, data_bitrate)
    nominal, fast = fd_phase_bits(can_id, data, extended, brs)
    bits, duration_ns = timing.frame(fd(can_id, data, extended, brs))
    assert bits == nominal + fast
    assert duration_ns == round(fd_delivery_ns(can_id, data, bitrate, data_bitrate, extended, brs))
    if not brs:     # without a bit-rate switch every bit runs at the nominal rate, whatever data_bitrate says
        assert fast == 0 and duration_ns == round((bits - 3) * 1e9 / bitrate)


def test_fd_frame_time_matches_the_oracle_on_random_frames():
    import random

    from buscontract.frame_bits import FD_LENGTHS

    rng = random.Random(7)
    timing = FrameTiming(1_000_000, 4_000_000)
    for _ in range(400):
        extended, brs = rng.random() < 0.3, rng.random() < 0.7
        can_id = rng.randrange(1 << (29 if extended else 11))
        data = bytes(rng.choice([0x00, 0xFF, rng.getrandbits(8)]) for _ in range(rng.choice(FD_LENGTHS)))
        assert timing.duration_ns(fd(can_id, data, extended, brs)) == \
            round(fd_delivery_ns(can_id, data, 1_000_000, 4_000_000, extended, brs))


def test_fd_rough_figures_at_1m_5m():
    """QUIRKS.md: a 64-byte FD frame at 1 M / 5 M takes about 150 µs (up to ≈ 169 µs with worst-case stuffing,
    ≈ 139 µs unstuffed), a 16-byte one about 60–72 µs; without BRS a 64-byte frame takes ≈ 0.6 ms."""
    exact = FrameTiming(1_000_000, 5_000_000)
    worst = FrameTiming(1_000_000, 5_000_000, exact=False)
    for can_id, data in [(0x123, bytes(range(64))), (0x000, bytes(64)), (0x7FF, bytes([0xFF] * 64))]:
        assert 136_000 <= exact.duration_ns(fd(can_id, data)) <= worst.duration_ns(fd(can_id, data)) <= 169_000
        assert 560_000 <= exact.duration_ns(fd(can_id, data, brs=False)) <= 720_000
    assert 58_000 <= exact.duration_ns(fd(0x123, bytes(range(16)))) <= worst.duration_ns(fd(0x123, bytes(16))) \
        <= 72_000


@pytest.mark.parametrize("bitrate,data_bitrate", RATES + [(1_000_000, None)])
def test_network_delivers_fd_frames_at_their_wire_time(bitrate, data_bitrate):
    """Back to back on the network: each frame ends its wire time after it starts, the next starts 3 nominal bits
    (intermission) later; classic frames never use data_bitrate; data_bitrate None runs BRS frames at bitrate."""
    network = LockstepNetwork(bitrate=bitrate, data_bitrate=data_bitrate)
    sender, receiver = network.attach("sender"), network.attach("receiver")
    frames = [fd(0x100, bytes(range(64))), fd(0x101, bytes(range(64)), brs=False), frame(0x102, bytes(8)),
              fd(0x103, b""), fd(0x18DAF110, bytes([0x55] * 12), extended=True)]      # in arbitration order
    for message in frames:
        sender.send(message)
    network.advance(20 * MS)
    received = receiver.drain()
    assert [m.arbitration_id for m in received] == [m.arbitration_id for m in frames]
    start = 0       # exact ends in ns from the latencies (all queued at 0); timestamps resolve only microseconds
    for message, got in zip(frames, received):
        if message.is_fd:
            took = fd_delivery_ns(message.arbitration_id, bytes(message.data), bitrate, data_bitrate,
                                  message.is_extended_id, message.bitrate_switch)
        else:
            took = (oracle_frame_bits(message.arbitration_id, bytes(message.data)) - 3) * 1e9 / bitrate
        (end,) = network.stats.latencies_ns[message.arbitration_id]
        assert end == start + round(took)
        assert abs(virtual_ns_of(got.timestamp) - end) <= 500
        assert got.is_fd == message.is_fd and got.bitrate_switch == message.bitrate_switch
        start = end + round(3 * 1e9 / bitrate)          # intermission, at the nominal rate
    assert network.timing.data_bitrate == (data_bitrate or bitrate)


class _BitErrorAt:
    """A wire fault that fails the first attempt of every frame at one bit position."""

    def __init__(self, position: int) -> None:
        self.position, self.seen = position, set()

    def bit_error_position(self, node, message, bits, now_ns):
        key = (message.arbitration_id, bytes(message.data))
        if key in self.seen:
            return None
        self.seen.add(key)
        return self.position


@pytest.mark.parametrize("position", [5, 40, 300])
def test_an_error_in_the_fd_data_phase_is_timed_at_the_data_rate(position):
    """The bits before the error at their phase's rate, then the 14-bit error frame at the nominal rate."""
    from harness.bus.network import ERROR_FRAME_BITS

    message = fd(0x123, bytes(range(64)))
    recorded = []
    network = LockstepNetwork(bitrate=1_000_000, data_bitrate=5_000_000, wire_faults=[_BitErrorAt(position)])
    network.listeners.append(recorded.append)
    network.attach("sender").send(message)
    network.attach("receiver")
    network.advance(5 * MS)
    error, delivered = recorded
    wire = __import__("can_wire_oracle").fd_wire(0x123, bytes(range(64)))
    elapsed = sum(1000.0 if phase == "nominal" else 200.0 for _, phase in wire[:position])
    error_end = round(elapsed + ERROR_FRAME_BITS * 1000.0)
    assert error.is_error_frame and abs(virtual_ns_of(error.timestamp) - error_end) <= 500
    (end,) = network.stats.latencies_ns[0x123]
    assert end == error_end + 3_000 + round(fd_delivery_ns(0x123, bytes(range(64)), 1_000_000, 5_000_000))
