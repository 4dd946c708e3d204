"""The compiled plant side (harness/kernel/plant_side_type.c) is held to its Python reference: the sensor chain bit
for bit for every registered kind, any windows, seeds and signals (NaN and infinities included), with the same
errors; Python's random streams (MT19937, random(), gauss()) reproduced draw for draw; the sensor frames (E2E
counter and CRC-8, dropouts and deferred values through the reference's encoders), the operator's frames and SYNC
in the order and with the payloads the Python path queues them; the actuator receiver's checks, plant inputs,
counts and safe state; and the trace rows."""
from __future__ import annotations

import ctypes
import gc
import math
import random
import weakref

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import can

from buscontract.codec import CodecError, codecs_for
from buscontract.frames import frame_io
from buscontract.e2e import E2ESender
from buscontract.sync import SyncConvention, SyncSender
from harness import _kernel
from harness.bus.faults import build_bus_faults, seeded_random
from harness.bus.network import LockstepNetwork
from harness.bus.plant_nodes import ActuatorReceiver, SensorPublisher
from harness.robot import find_robot
from harness.sensors.chain import ChannelSpec, SensorChain, SensorFault, SensorSpec
from harness.sensors.kinds import SENSOR_KINDS
from harness.traces import TraceRecorder

MS = 1_000_000
SYNC = SyncConvention.for_robot("tendril")


def _never_refused(node, arbitration_id):
    raise AssertionError(f"node {node} refused 0x{arbitration_id:X}: this test never fills a queue")


class _ChainKernel:
    """A PlantSide with only a sensor chain (and SYNC, which it always sends) on a bus of its own, the bus run on
    with each step so that SYNC never fills its queue."""

    def __init__(self, chain: SensorChain, outputs):
        self.bus = _kernel.Bus(1e6, 1e6, 10 * MS, 1)
        plant, sync = self.bus.add_node(False), self.bus.add_node(False)
        codec = SYNC.sync
        self.kernel = _kernel.PlantSide(self.bus, plant, sync, ctypes.addressof(outputs), len(outputs), None,
                                        chain.compiled_channels(range(len(outputs))), (),
                                        (codec.frame_id, 0, codec.length, codec.compiled_rows, 0),
                                        None, SYNC.encode_sync, None, _never_refused, None, outputs)

    def step(self, t_ns: int) -> None:
        self.bus.advance(t_ns)
        self.kernel.step(t_ns)

    @property
    def measured(self) -> tuple[float, ...]:
        return self.kernel.measured


def test_every_registered_kind_has_a_compiled_form():
    assert set(_kernel.SENSOR_KINDS) == set(SENSOR_KINDS)
    for kind, cls in SENSOR_KINDS.items():
        assert set(_kernel.sensor_kind_parameters(kind)) == set(cls.parameters), kind


@given(seed=st.integers(0, 2**64 - 1), name=st.text(max_size=12), before=st.integers(0, 3),
       draws=st.integers(0, 700))
@settings(max_examples=60, deadline=None)
def test_random_streams_draw_as_python_does(seed, name, before, draws):
    """MT19937, random() and gauss() with its cached second value (handed over cached or not), past regenerations
    of the state (624 words)."""
    reference = seeded_random(seed, name)
    for _ in range(before):
        reference.gauss(0.0, 1.0)
    chain = SensorChain(SensorSpec("t", {"x": ChannelSpec("x", "1", {})}, "t"))
    element = SENSOR_KINDS["noise"]("x", random.Random(), sigma=1.0)
    element.rng.setstate(reference.getstate())
    chain.elements[0] = [element]
    outputs = (ctypes.c_double * 1)()
    kernel = _ChainKernel(chain, outputs)
    for n in range(draws):
        kernel.step(n * MS)
        assert kernel.measured[0] == reference.gauss(0.0, 1.0), n


def _fault(kind: str, data) -> dict[str, float]:
    draw = data.draw
    finite = st.floats(-10, 10, allow_nan=False)
    parameters = {
        "offset": lambda: {"value": draw(finite)},
        "drift": lambda: {"rate": draw(finite), "random_walk": draw(st.floats(0, 1))},
        "nonlinearity": lambda: {"fraction": draw(st.floats(-1, 1)), "full_scale": draw(st.floats(0.1, 100))},
        "noise": lambda: {"sigma": draw(st.floats(0, 2))},
        "spikes": lambda: {"probability": draw(st.floats(0, 1)), "amplitude": draw(finite)},
        "range": lambda: {"low": -1.0, "high": draw(st.floats(-0.5, 3))},
        "resolution": lambda: {"step": draw(st.sampled_from([1e-3, 0.25, 1, 3]))},
        "stuck_at": lambda: draw(st.sampled_from([{}, {"value": 0.5}])),
        "delay": lambda: {"samples": draw(st.integers(1, 40))},
        "dropout": lambda: {"probability": draw(st.floats(0, 1))},
    }
    return parameters[kind]()


@st.composite
def chains(draw):
    """A two-channel sensor spec and a handful of faults of any kind, windowed or not, in any order."""
    data = draw(st.data())
    settings_of = {}
    for channel in ("x", "y"):
        chosen = {}
        if draw(st.booleans()):
            chosen["noise"] = draw(st.floats(0, 0.5))
        if draw(st.booleans()):
            chosen["resolution"] = draw(st.sampled_from([1e-3, 0.1, 0.5]))
        if draw(st.booleans()):
            chosen["range"] = [-2.0, 2.0]
        if draw(st.booleans()):
            chosen.update(nonlinearity=draw(st.floats(-0.1, 0.1)), full_scale=5.0)
        settings_of[channel] = chosen
    faults = []
    for _ in range(draw(st.integers(0, 6))):
        kind = draw(st.sampled_from(sorted(SENSOR_KINDS)))
        start = draw(st.sampled_from([0.0, 0.0, 0.013, 0.05]))
        end = draw(st.sampled_from([None, None, 0.08, 0.2]))
        faults.append(SensorFault(draw(st.sampled_from(["x", "y"])), kind, _fault(kind, data), start,
                                  end if end is None or end > start else None, f"f{len(faults)}"))
    spec = SensorSpec("t", {c: ChannelSpec(c, "m", s) for c, s in settings_of.items()}, "t")
    return spec, faults, draw(st.integers(0, 2**32))


def _signal(kind: str, n: int) -> tuple[float, float]:
    if kind == "smooth":
        return 1.7 * math.sin(0.05 * n), 0.3 * math.cos(0.031 * n) + 1e-3 * n
    if kind == "steps":
        return float(n // 17 % 5) - 2.0, (n % 7) * 0.125
    return (math.nan if n % 29 == 5 else math.sin(n)), math.inf if n == 70 else 0.5


@given(chain=chains(), signal=st.sampled_from(["smooth", "steps", "gaps"]), steps=st.integers(1, 250))
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_the_compiled_chain_samples_as_the_reference(chain, signal, steps):
    spec, faults, seed = chain
    reference, compiled = SensorChain(spec, faults, seed), SensorChain(spec, faults, seed)
    outputs = (ctypes.c_double * 2)()
    kernel = _ChainKernel(compiled, outputs)
    measured = [0.0, 0.0]
    for n in range(steps):
        t_ns = n * MS
        outputs[0], outputs[1] = _signal(signal, n)
        try:
            reference.sample(t_ns, list(outputs), measured)
        except (ValueError, OverflowError) as error:
            with pytest.raises(type(error)) as raised:
                kernel.step(t_ns)
            assert str(raised.value) == str(error)
            return
        kernel.step(t_ns)
        np.testing.assert_array_equal(kernel.measured, measured, err_msg=f"step {n}")
        assert [math.copysign(1, v) for v in kernel.measured] == [math.copysign(1, v) for v in measured]


class _Recording:
    """A bus endpoint that keeps what is sent through the frame-level API."""

    def __init__(self):
        self.frames = []

    def send_frame(self, arbitration_id, data, flags=0):
        self.frames.append((arbitration_id, flags, bytes(data)))

    def drain_frames(self):
        return []


OPERATOR_ID = 0x7F0


@given(rows=st.lists(st.lists(st.floats(-0.6, 0.6), min_size=9, max_size=9), min_size=1, max_size=60),
       dropouts=st.lists(st.tuples(st.integers(0, 59), st.integers(0, 8))),
       refused=st.none() | st.tuples(st.integers(0, 59), st.integers(0, 8)), offset=st.integers(0, 40))
@settings(max_examples=80, deadline=None)
def test_the_compiled_frames_are_the_reference_frames(rows, dropouts, refused, offset):
    """The Tendril's sensor messages at their cycles (dropouts and values out of range included), an operator
    frame sent between them and SYNC, and SYNC with its counter: on the wire exactly the frames the Python path
    sends; a value the codec refuses raises the reference's error."""
    mapping = find_robot("tendril").signal_mapping()
    channels = SensorChain(find_robot("tendril").sensor_spec()).channels
    values = [0.0] * len(channels)
    reference = SensorPublisher(_Recording(), mapping, channels, values)
    compiled = SensorPublisher(_Recording(), mapping, channels, [0.0] * len(channels))
    network = LockstepNetwork(compiled=True)
    for name in ("plant", "operator", "sync"):
        network.attach(name)
    monitor = network.attach("monitor")

    def operator(t_ns):
        if t_ns % (3 * MS) == 0:
            network.submit_frame("operator", OPERATOR_ID, 0, bytes([t_ns // MS % 256]))

    outputs = (ctypes.c_double * len(channels))()
    codec = SYNC.sync
    kernel = _kernel.PlantSide(network.core, network.node_index("plant"), network.node_index("sync"),
                               ctypes.addressof(outputs), len(outputs), None,
                               tuple((i, ()) for i in range(len(outputs))),
                               compiled.compiled_messages(),
                               (codec.frame_id, 0, codec.length, codec.compiled_rows, 0),
                               compiled.deferred_encode, SYNC.encode_sync, operator, network.refused, None,
                               outputs)
    sync = SyncSender(SYNC)
    for step, channel in dropouts:
        if step < len(rows):
            rows[step][channel] = math.nan
    if refused is not None and refused[0] < len(rows):
        rows[refused[0]][refused[1]] = 1e9       # outside every sensor signal's range: the codec refuses it
    for n, row in enumerate(rows):
        t_ns = (n + offset) * MS
        network.advance(t_ns)
        values[:] = row
        outputs[:] = row
        try:
            reference.step(t_ns)
        except CodecError as error:
            with pytest.raises(CodecError) as raised:
                kernel.step(t_ns)
            assert str(raised.value) == str(error)
            return
        expected = reference.bus.frames
        if t_ns % (3 * MS) == 0:
            expected.append((OPERATOR_ID, 0, bytes([t_ns // MS % 256])))
        counter, sync_frame = sync.frame(t_ns)
        expected.append((codec.frame_id, 0, sync_frame))
        assert kernel.step(t_ns) == counter.counter
        network.advance(t_ns + MS - 1)
        assert [(i, f, bytes(d)) for i, f, d in monitor.drain_frames()] == sorted(expected, key=lambda e: e[0]), n
        reference.bus.frames = []


def test_trace_rows_are_the_recorders_rows():
    outputs = (ctypes.c_double * 3)(1.5, -2.0, math.nan)
    spec = SensorSpec("t", {"a": ChannelSpec("a", "m", {"noise": 0.1}), "b": ChannelSpec("b", "m", {})}, "t")
    reference, compiled = SensorChain(spec, seed=3), SensorChain(spec, seed=3)
    traces = [TraceRecorder(5, ["p", "q", "r"], ["a", "b"], ["d1", "d2"]) for _ in range(2)]
    bus = _kernel.Bus(1e6, 1e6, 10 * MS, 1)
    codec = SYNC.sync
    arrays = traces[1]
    kernel = _kernel.PlantSide(bus, bus.add_node(False), bus.add_node(False), ctypes.addressof(outputs), 3, None,
                               compiled.compiled_channels([0, 1]), (),
                               (codec.frame_id, 0, codec.length, codec.compiled_rows, 0), None, SYNC.encode_sync,
                               None, _never_refused, (arrays.time, arrays.truth, arrays.measured, arrays.diag, 5, 2),
                               outputs)
    measured = [0.0, 0.0]
    for n, diag in enumerate([(1.0, 2), None, (math.nan, -1)]):
        outputs[0] = 0.1 * n
        reference.sample(n * MS, [outputs[0], outputs[1]], measured)
        traces[0].record(n, n * 1e-3, outputs, measured, diag)
        kernel.step(n * MS)
        kernel.record_row(n, n * 1e-3, diag)
    traces[1].note_rows(kernel.rows)
    for (name, expected), (other, got) in zip(traces[0].columns().items(), traces[1].columns().items()):
        assert name == other
        np.testing.assert_array_equal(got, expected, err_msg=name)
    with pytest.raises(IndexError):
        kernel.record_row(5, 0.0, None)
    with pytest.raises(ValueError, match="one value per diag column"):
        kernel.record_row(1, 0.0, (1.0,))


INPUTS = ["u_cmd_1", "u_cmd_2", "u_cmd_3", "T_cmd_1", "T_cmd_2", "T_cmd_3"]
OUTPUTS = ["u_1", "u_2", "u_3", "T_1", "T_2", "T_3"]
COMMAND_DAMAGE = ("none", "none", "none", "corrupt", "short", "repeat", "skip", "other id", "remote")


def _receiver(network, name, actuation):
    inputs = (ctypes.c_double * len(INPUTS))()
    outputs = (ctypes.c_double * len(OUTPUTS))(0.004, -0.002, -0.002, 9.0, 6.0, 6.0)
    return ActuatorReceiver(network.attach(name), find_robot("tendril").signal_mapping(), {"actuation": actuation},
                            INPUTS, inputs, OUTPUTS, outputs), inputs, outputs


@given(steps=st.lists(st.lists(st.tuples(st.sampled_from(COMMAND_DAMAGE), st.floats(-0.02, 0.02)), max_size=3),
                      min_size=1, max_size=80), actuation=st.sampled_from([0.0, 1.0]))
@settings(max_examples=120, deadline=None)
def test_the_compiled_receiver_takes_commands_as_the_reference(steps, actuation):
    """Command traffic of any shape — good frames, corrupted, short, repeated and skipped counters, other ids,
    remote frames, silences that reach the command timeout — gives the same plant inputs, the same rejected and
    lost counts and the same safe-state episodes through the compiled receiver as through ActuatorReceiver."""
    message = "MotorCommand" if actuation == 0.0 else "TensionCommand"
    codec = codecs_for("tendril")[message]
    runs = []
    for compiled in (False, True):
        network = LockstepNetwork(compiled=True)
        dut = network.attach("dut")
        receiver, inputs, outputs = _receiver(network, "plant", actuation)
        network.attach("sync")
        kernel = None
        if compiled:
            kernel = _kernel.PlantSide(
                network.core, network.node_index("plant"), network.node_index("sync"),
                ctypes.addressof(outputs), len(outputs),
                (ctypes.addressof(inputs), len(inputs), receiver.compiled_accepted(), receiver.timeout_ns, receiver),
                (), (), (SYNC.sync.frame_id, 0, SYNC.sync.length, SYNC.sync.compiled_rows, 0), None,
                SYNC.encode_sync, None, network.refused, None, outputs)
        sender = E2ESender(codec)
        trace = []
        for n, frames in enumerate(steps):
            for damage, value in frames:
                data = bytearray(sender.encode([value, -value, value / 2] if actuation == 0.0 else
                                               [5 + 100 * value, 5.0, 5.0]))
                if damage == "corrupt":
                    data[n % len(data)] ^= 1 << (n % 8)
                elif damage == "short":
                    data = data[:5]
                elif damage == "repeat":
                    sender.counter = (sender.counter - 1) % 16
                elif damage == "skip":
                    sender.counter = (sender.counter + 3) % 16
                frame_id = 0x7FE if damage == "other id" else codec.frame_id
                dut.send_frame(frame_id, bytes(data), 2 if damage == "remote" else 0)
            network.advance(n * MS)
            if kernel is None:
                receiver.step(n * MS)
            else:
                kernel.step(n * MS)
            trace.append(tuple(inputs))
        runs.append((trace, dict(receiver.rejected), dict(receiver.lost), receiver.command_timeouts))
    assert runs[1] == runs[0]


def _sync_only(network):
    outputs = (ctypes.c_double * 1)()
    codec = SYNC.sync
    return _kernel.PlantSide(network.core, network.node_index("plant"), network.node_index("sync"),
                             ctypes.addressof(outputs), 1, None, (), (),
                             (codec.frame_id, 0, codec.length, codec.compiled_rows, 0), None, SYNC.encode_sync, None,
                             network.refused, None, outputs)


def test_a_full_queue_raises_what_the_nodes_endpoint_raises():
    """With the bus never advanced, SYNC fills the sync node's 256-frame queue: the compiled plant side raises the
    endpoint's own CanOperationError at the same frame as the Python path (a delay fault can do this in a run)."""
    outcomes = []
    for compiled in (False, True):
        network = LockstepNetwork(compiled=True)
        for name in ("plant", "sync"):
            network.attach(name)
        kernel = _sync_only(network)
        sync, (send, _) = SyncSender(SYNC), frame_io(network.attach("sync-python"))
        with pytest.raises(can.CanOperationError) as raised:
            for n in range(1000):
                if compiled:
                    kernel.step(n * MS)
                else:
                    send(SYNC.sync.frame_id, sync.frame(n * MS)[1], 0)
        outcomes.append((n, str(raised.value).replace("sync-python", "sync")))
    assert outcomes[0] == outcomes[1] == (256, "lockstep:sync: transmit queue full, frame 0x20 refused")


def test_sync_time_past_two_to_the_53_ns_is_encoded_exactly():
    """Past 2^53 ns (104 days) a double no longer holds every ns: SYNC goes to the reference encoder (the frames
    are caught as they are queued, through the bus's sender-fault hook)."""
    network = LockstepNetwork(compiled=True)
    for name in ("plant", "sync"):
        network.attach(name)
    kernel = _sync_only(network)
    queued = []
    network.core.send_faults(((-1, SYNC.sync.frame_id),), lambda *frame: queued.append(frame) or True)
    times = (2**53 - 1, 2**53, 2**53 + 1, 2**59 + 3)
    for t_ns in times:
        kernel.step(t_ns)
    assert [SYNC.decode_sync(frame[4]).time_ns for frame in queued] == list(times)


def test_misuse_of_the_compiled_types_is_an_error_not_a_crash():
    with pytest.raises(RuntimeError, match="not configured"):
        _kernel.PlantSide.__new__(_kernel.PlantSide).step(0)
    with pytest.raises(RuntimeError, match="not configured"):
        _kernel.PlantSide.__new__(_kernel.PlantSide).record_row(0, 0.0, None)
    bus = _kernel.Bus(1e6, 1e6, 10 * MS, 1)
    with pytest.raises(RuntimeError, match="initialised once"):
        bus.__init__(1e6, 1e6, 10 * MS, 1)
    half = _kernel.PlantSide.__new__(_kernel.PlantSide)     # a configuration refused half-way is not a configuration
    outputs = (ctypes.c_double * 1)()
    node = bus.add_node(False)
    with pytest.raises(ValueError, match="no compiled form"):
        half.__init__(bus, node, node, ctypes.addressof(outputs), 1, None,
                      ((0, (("no-such-kind", (), 0, -1, random.Random().getstate(), ()),)),), (),
                      (SYNC.sync.frame_id, 0, SYNC.sync.length, SYNC.sync.compiled_rows, 0), None, SYNC.encode_sync,
                      None, _never_refused, None, outputs)
    with pytest.raises(RuntimeError, match="not configured"):
        half.step(0)


def test_a_bus_in_a_cycle_with_its_fault_callback_is_collected():
    """A network's compiled bus holds the network's fault callback, and the network the bus: the bus takes part in
    garbage collection, so a campaign's faulted runs do not leak their buses."""

    class Owner:
        def __init__(self):
            self.core = _kernel.Bus(1e6, 1e6, 10 * MS, 1)
            self.core.add_node(False)
            self.core.send_faults(((-1, 0x200),), self.faulted)

        def faulted(self, *frame):
            return True

    owner = Owner()
    alive = weakref.ref(owner)
    del owner
    gc.collect()
    assert alive() is None
