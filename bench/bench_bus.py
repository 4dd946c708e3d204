"""Frames per second through the lockstep bus with its timing model (exact stuffing and the worst-case fast mode),
for random payloads and for the Tendril's own 1 kHz traffic; and µs per step of the plant-side nodes.
Prints figures and the ratio to a real 1 Mbit/s bus; asserts nothing."""
from __future__ import annotations

import random
import time

import can

from buscontract.codec import codecs_for
from buscontract.e2e import E2ESender
from harness.robot import find_robot
from harness.bus.network import LockstepNetwork
from harness.bus.plant_nodes import ActuatorReceiver, SensorPublisher

FRAMES = 60_000
REPEATS = 3  # best of: the machine is shared
REAL_BUS_FRAMES_PER_S = 1e6 / 111   # 8-byte frames at 1 Mbit/s without stuffing: the physical ceiling


def random_frames(exact: bool, compiled: bool = False) -> float:
    rng = random.Random(1)
    messages = [can.Message(arbitration_id=0x200 + i % 5, data=rng.randbytes(8), is_extended_id=False, check=False)
                for i in range(FRAMES)]
    network = LockstepNetwork(exact_stuffing=exact, compiled=compiled)
    sender, receiver = network.attach("sender"), network.attach("receiver")
    started = time.perf_counter()
    for i, message in enumerate(messages):
        if i % 7 == 0:
            network.advance(network.now_ns + 1_000_000)
            receiver.drain()
        sender.send(message)
    network.advance(network.now_ns + 1_000_000_000)
    receiver.drain()
    elapsed = time.perf_counter() - started
    network.close()
    return FRAMES / elapsed


def tendril_traffic(exact: bool, steps: int = 10_000) -> tuple[float, float, float]:
    """Plant publisher + actuator receiver + a DUT-side command sender and heartbeat, 1 ms steps."""
    network = LockstepNetwork(exact_stuffing=exact)
    plant, dut = network.attach("plant"), network.attach("dut")
    mapping = find_robot("tendril").signal_mapping()
    channels = ["dL_1", "dL_2", "dL_3", "T_1", "T_2", "T_3", "u_1", "u_2", "u_3"]
    values = [0.0, 0.0, 0.0, 5.0, 5.0, 5.0, 0.0, 0.0, 0.0]
    inputs, outputs = [0.0] * 6, [0.0] * 6
    names = ["u_cmd_1", "u_cmd_2", "u_cmd_3", "T_cmd_1", "T_cmd_2", "T_cmd_3"]
    publisher = SensorPublisher(plant, mapping, channels, values)
    receiver = ActuatorReceiver(plant, mapping, {"actuation": 0.0}, names, inputs,
                                ["u_1", "u_2", "u_3", "T_1", "T_2", "T_3"], outputs)
    command = E2ESender(codecs_for("tendril")["MotorCommand"])
    node_time = 0.0
    started = time.perf_counter()
    for n in range(steps):
        now = n * 1_000_000
        network.advance(now)
        values[0] = 1e-6 * (n % 1000)
        values[3] = 5.0 + 1e-3 * (n % 500)
        t0 = time.perf_counter()
        receiver.step(now)
        publisher.step(now)
        node_time += time.perf_counter() - t0
        network.advance(now + 500_000)
        dut.drain()
        dut.send(can.Message(arbitration_id=0x100, data=command.encode([1e-6 * (n % 100), 0.0, 0.0]),
                             is_extended_id=False, check=False))
    network.advance(steps * 1_000_000)
    elapsed = time.perf_counter() - started
    frames = network.stats.frames
    mean, peak = network.stats.load(steps * 1_000_000)
    network.close()
    return frames / elapsed, node_time / steps * 1e6, peak


def wire_lengths(lengths_of, frames: list[tuple[int, bytes, bool]], fd: bool) -> float:
    """Exact frame lengths per second (stuff bits counted, CRC computed): the arithmetic alone."""
    started = time.perf_counter()
    if fd:
        for can_id, data, extended in frames:
            lengths_of(can_id, data, extended, True)
    else:
        for can_id, data, extended in frames:
            lengths_of(can_id, data, extended)
    return len(frames) / (time.perf_counter() - started)


def wire_figures() -> None:
    """The compiled exact lengths (buscontract._wire) against the Python reference (buscontract.frame_bits)."""
    from buscontract import _wire, frame_bits

    rng = random.Random(2)
    classic = [(rng.randrange(0x800), rng.randbytes(8), False) for _ in range(FRAMES)]
    fd = [(rng.randrange(0x800), rng.randbytes(64), False) for _ in range(FRAMES // 10)]
    print("exact frame lengths alone (stuffing and CRC), random payloads, one core")
    for label, frames, is_fd, width in (("classic 8 bytes", classic, False, 8), ("FD 64 bytes", fd, True, 64)):
        reference = max(wire_lengths(frame_bits.fd_frame_bits if is_fd else frame_bits.classic_frame_bits, frames,
                                     is_fd) for _ in range(REPEATS))
        compiled = max(wire_lengths(_wire.fd_frame_bits if is_fd else _wire.classic_frame_bits, frames, is_fd)
                       for _ in range(REPEATS))
        print(f"  {label:16s} Python {reference:>11,.0f} frames/s   compiled {compiled:>11,.0f} frames/s   "
              f"= {compiled / reference:5.1f}x")


def blf_writes(write_all, path: str) -> float:
    """Frames per second from the first write to the closed file (containers deflated, header rewritten)."""
    started = time.perf_counter()
    write_all(path)
    return FRAMES / (time.perf_counter() - started)


def blf_figures() -> None:
    """python-can's BLFWriter against the compiled one (harness._blf, the same bytes) on the rig's 1 kHz clock."""
    import tempfile
    from pathlib import Path

    from harness import _blf
    from harness.bus.vtime import timestamp_of

    rng = random.Random(3)
    messages = [can.Message(timestamp=timestamp_of(n * 333_333), arbitration_id=0x200 + n % 5, data=rng.randbytes(8),
                            is_extended_id=False, channel=1, check=False) for n in range(FRAMES)]
    rows = [(m.timestamp, m.arbitration_id, 0, 8, bytes(m.data), 1) for m in messages]

    def python_can(path):
        writer = can.BLFWriter(path)
        for message in messages:
            writer.on_message_received(message)
        writer.stop()

    def compiled_messages(path):
        with _blf.BlfWriter(path) as writer:
            for message in messages:
                writer.write_message(message)

    def compiled_fields(path):
        with _blf.BlfWriter(path) as writer:
            write = writer.write
            for row in rows:
                write(*row)

    def compiled_many(path):
        with _blf.BlfWriter(path) as writer:
            writer.write_many(rows)

    with tempfile.TemporaryDirectory() as directory:
        path = str(Path(directory) / "bench.blf")
        reference = max(blf_writes(python_can, path) for _ in range(REPEATS))
        print(f"BLF log, {FRAMES} 8-byte frames to a closed file (python-can BLFWriter {reference:>9,.0f} frames/s)")
        for label, write_all in (("write_message(msg)", compiled_messages), ("write(*fields)", compiled_fields),
                                 ("write_many(tuples)", compiled_many)):
            rate = max(blf_writes(write_all, path) for _ in range(REPEATS))
            print(f"  compiled {label:20s} {rate:>11,.0f} frames/s   = {rate / reference:5.1f}x python-can")


def compiled_core_frames() -> float:
    """Frames/s through the compiled bus alone (harness._kernel.Bus: submit, arbitration, exact stuffing, delivery
    to one receiver, statistics), fed and drained as tuples: the kernel's figure, without python-can messages."""
    from harness import _kernel

    rng = random.Random(1)
    payloads = [rng.randbytes(8) for _ in range(FRAMES)]
    bus = _kernel.Bus(1e6, 1e6, 10_000_000, 1)
    sender, receiver = bus.add_node(False), bus.add_node(False)
    submit, advance, drain = bus.submit, bus.advance, bus.drain
    started = time.perf_counter()
    for i, data in enumerate(payloads):
        if i % 7 == 0:
            advance(bus.now_ns + 1_000_000)
            drain(receiver)
        submit(sender, 0x200 + i % 5, 0, 8, data)
    advance(bus.now_ns + 1_000_000_000)
    drain(receiver)
    return FRAMES / (time.perf_counter() - started)


def main() -> None:
    wire_figures()
    blf_figures()
    print(f"lockstep bus, {FRAMES} random 8-byte frames (ceiling of a real 1 Mbit/s bus: "
          f"{REAL_BUS_FRAMES_PER_S:,.0f} frames/s)")
    for exact in (True, False):
        rate = max(random_frames(exact) for _ in range(REPEATS))
        label = "exact stuffing" if exact else "worst-case (fast mode)"
        print(f"  {label:24s} {rate:>10,.0f} frames/s  = {rate / REAL_BUS_FRAMES_PER_S:5.1f}x a real bus")
    rate = max(random_frames(True, compiled=True) for _ in range(REPEATS))
    print(f"  {'compiled, exact stuffing':24s} {rate:>10,.0f} frames/s  = {rate / REAL_BUS_FRAMES_PER_S:5.1f}x a real bus "
          f"(python-can messages in and out)")
    rate = max(compiled_core_frames() for _ in range(REPEATS))
    print(f"  {'compiled core alone':24s} {rate:>10,.0f} frames/s  = {rate / REAL_BUS_FRAMES_PER_S:5.1f}x a real bus "
          f"(frames as tuples; issue 11's kernel target: >= 1 000 000)")
    print("Tendril 1 kHz traffic (3 sensor frames/ms + motor positions/10 ms + command), 10 s simulated")
    for exact in (True, False):
        rate, node_us, peak = max((tendril_traffic(exact) for _ in range(REPEATS)), key=lambda r: r[0])
        label = "exact stuffing" if exact else "worst-case (fast mode)"
        print(f"  {label:24s} {rate:>10,.0f} frames/s, plant-side nodes {node_us:5.1f} us/step, "
              f"peak load {peak:.1%}")
    print("target: >= 100 000 frames/s in-process")


if __name__ == "__main__":
    main()
