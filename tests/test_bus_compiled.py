"""The compiled lockstep bus (harness/kernel/bus.c via `LockstepNetwork(compiled=True)`) against the Python model
(harness/bus/network.py) on traffic hypothesis makes up: several nodes (one receiving its own frames, one
leaving mid-run), classic, extended, remote and CAN FD frames with and without bit-rate switch, bursts that
overflow a controller's queue, advances of any length, and sender faults of every kind on ids or nodes (the
compiled bus hands their frames to the faults in Python). Both deliver the same frames at the same times to the
same nodes, refuse the same frames, keep the same statistics and fault counts and write the same BLF bytes; and
what the compiled bus does not model is refused with the reason."""
from __future__ import annotations

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.bus.faults import BuiltFaults, build_bus_faults
from harness.bus.network import CompiledBusError, LockstepNetwork
from harness.bus.recorder import Recorder

FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
NODES = ("plant", "dut", "self", "leaver", "monitor")


@st.composite
def frames(draw) -> can.Message:
    kind = draw(st.sampled_from(["classic", "extended", "remote", "fd", "fd_brs"]))
    extended = kind == "extended" or (kind.startswith("fd") and draw(st.booleans()))
    can_id = draw(st.integers(0, (1 << (29 if extended else 11)) - 1) | st.sampled_from([0x10, 0x200, 0x201]))
    if kind == "remote":
        return can.Message(arbitration_id=can_id, is_remote_frame=True, dlc=draw(st.integers(0, 8)),
                           is_extended_id=extended, check=False)
    if kind.startswith("fd"):
        data = draw(st.binary(min_size=0, max_size=64).map(lambda b: b[:max(n for n in FD_LENGTHS if n <= len(b))]))
        return can.Message(arbitration_id=can_id, data=data, is_fd=True, bitrate_switch=kind == "fd_brs",
                           error_state_indicator=draw(st.booleans()), is_extended_id=extended, check=False)
    return can.Message(arbitration_id=can_id, data=draw(st.binary(max_size=8)), is_extended_id=extended,
                       check=False)


operations = st.lists(st.one_of(
    st.tuples(st.just("send"), st.sampled_from(NODES[:4]), frames()),
    st.tuples(st.just("burst"), st.sampled_from(NODES[:2]), frames(), st.integers(1, 300)),
    st.tuples(st.just("advance"), st.integers(0, 3_000_000)),
    st.tuples(st.just("drain"), st.sampled_from(NODES)),
    st.tuples(st.just("leave"),),
), max_size=60)


def _seen(message: can.Message) -> tuple:
    return (message.timestamp, message.arbitration_id, message.is_extended_id, message.is_remote_frame,
            message.is_fd, message.bitrate_switch, message.error_state_indicator, message.dlc, bytes(message.data),
            message.channel, message.is_rx, message.is_error_frame)


MESSAGE_IDS = {"Low": 0x10, "Sensor": 0x200, "Other": 0x201}
SEND_FAULTS = {"drop": {"probability": st.floats(0, 1), "burst": st.integers(1, 4)},
               "delay": {"delay": st.floats(1e-5, 0.003), "jitter": st.floats(0, 0.002)},
               "reorder": {"probability": st.floats(0, 1)},
               "corrupt": {"probability": st.floats(0, 1), "bits": st.integers(1, 12)},
               "frozen": {}, "silence": {}}


@st.composite
def send_faults(draw) -> list[dict]:
    specs = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(sorted(SEND_FAULTS)))
        spec = {"kind": kind, "start": draw(st.sampled_from([0.0, 0.001, 0.004]))}
        if draw(st.booleans()):
            spec["message"] = draw(st.sampled_from(sorted(MESSAGE_IDS)))
        else:
            spec["node"] = draw(st.sampled_from(NODES[:4]))
        if draw(st.booleans()):
            spec["end"] = spec["start"] + draw(st.sampled_from([0.002, 0.01]))
        spec.update({name: draw(value) for name, value in SEND_FAULTS[kind].items()})
        specs.append(spec)
    return specs


def _play(script, compiled: bool, log, fault_specs=()) -> tuple:
    faults = build_bus_faults(list(fault_specs), MESSAGE_IDS, set(NODES), 11)
    network = LockstepNetwork(bitrate=500_000, data_bitrate=2_000_000, compiled=compiled, send_faults=faults.send)
    recorder = Recorder(log)
    network.listeners.append(recorder)
    buses = {name: network.attach(name, receive_own_messages=name == "self") for name in NODES}
    seen, refused = [], 0
    for operation in script:
        if operation[0] == "send" and operation[1] in network.nodes:
            refused += not network.submit(operation[1], operation[2])
        elif operation[0] == "burst":
            refused += sum(not network.submit(operation[1], operation[2]) for _ in range(operation[3]))
        elif operation[0] == "advance":
            network.advance(network.now_ns + operation[1])
            seen.append(("now", network.now_ns, network.bus_free_ns))
        elif operation[0] == "drain" and operation[1] in network.nodes:
            seen.append((operation[1], [_seen(m) for m in buses[operation[1]].drain()]))
        elif operation[0] == "leave" and "leaver" in network.nodes:
            buses["leaver"].shutdown()
    network.advance(network.now_ns + 50_000_000)
    seen += [(name, [_seen(m) for m in buses[name].drain()]) for name in NODES if name in network.nodes]
    stats = network.stats
    figures = (stats.frames, stats.last_end_ns, dict(stats.busy_by_window), dict(stats.latencies_ns),
               stats.load(network.now_ns), refused, [dict(f.counts) for f in faults.send], recorder.frames)
    network.close()
    recorder.close()
    assert recorder.frames == len(list(can.BLFReader(str(log))))    # the compiled bus's own writes counted
    return seen, figures


@settings(max_examples=250, deadline=None)
@given(operations)
def test_the_compiled_bus_equals_the_python_model(tmp_path_factory, script):
    folder = tmp_path_factory.mktemp("bus")
    compiled = _play(script, True, folder / "compiled.blf")
    reference = _play(script, False, folder / "reference.blf")
    assert compiled == reference
    assert (folder / "compiled.blf").read_bytes() == (folder / "reference.blf").read_bytes()


@settings(max_examples=300, deadline=None)
@given(operations, send_faults())
def test_the_compiled_bus_with_sender_faults_equals_the_python_model(tmp_path_factory, script, fault_specs):
    folder = tmp_path_factory.mktemp("faulted")
    compiled = _play(script, True, folder / "compiled.blf", fault_specs)
    reference = _play(script, False, folder / "reference.blf", fault_specs)
    assert compiled == reference
    assert (folder / "compiled.blf").read_bytes() == (folder / "reference.blf").read_bytes()


def test_what_the_compiled_bus_does_not_model_is_refused():
    faults = BuiltFaults.__new__(BuiltFaults)
    with pytest.raises(CompiledBusError, match="worst-case stuffing mode is modelled in Python only"):
        LockstepNetwork(exact_stuffing=False, compiled=True)
    with pytest.raises(CompiledBusError, match="wire faults and fault confinement .* are modelled in Python only"):
        LockstepNetwork(wire_faults=[object()], compiled=True)
    network = LockstepNetwork(compiled=True)
    with pytest.raises(CompiledBusError, match="BLF recorder only"):
        network.listeners.append(lambda message: None)
    del faults
