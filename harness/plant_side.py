"""The rig's plant side of one step — the command frames delivered so far into the plant's inputs (with the
command-timeout safe state), the plant's truth through the sensor chain, the sensor frames due, the operator's
frames, SYNC — and the step's trace row, either in one compiled call (harness._kernel.PlantSide, on the compiled
bus) or in Python, the executable reference it is held to (tests/test_path_parity.py)."""
from __future__ import annotations

from typing import Callable, Sequence

from buscontract.frames import codec_flags, frame_io
from buscontract.sync import SyncSender
from harness import _kernel
from harness.bus.plant_nodes import ActuatorReceiver, SensorPublisher
from harness.sensors.chain import SensorChain
from harness.traces import TraceRecorder


class PythonPlantSide:
    """The reference: the parts' own Python, in the order DESIGN.md §2 gives a step."""

    compiled = False

    def __init__(self, receiver: ActuatorReceiver, outputs: Sequence[float], sources: Sequence[int],
                 sensors: SensorChain, publisher: SensorPublisher, operator_step: Callable[[int], None],
                 sync: SyncSender, sync_bus, traces: TraceRecorder):
        self.receiver = receiver
        self.outputs, self.sources, self.sensors = outputs, list(sources), sensors
        self.truth = [0.0] * len(self.sources)
        self.measured = publisher.values          # the publisher encodes from this list, sampled in place
        self.publisher, self.operator_step, self.sync, self.traces = publisher, operator_step, sync, traces
        self._send_sync, _ = frame_io(sync_bus)
        codec = sync.convention.sync
        self._sync_id, self._sync_flags = codec.frame_id, codec_flags(codec)

    def step(self, t_ns: int) -> int:
        """Take the commands, sample, publish, let the operator send, then SYNC; the SYNC counter sent."""
        self.receiver.step(t_ns)
        truth, outputs = self.truth, self.outputs
        for i, source in enumerate(self.sources):
            truth[i] = outputs[source]
        self.sensors.sample(t_ns, truth, self.measured)
        self.publisher.step(t_ns)
        self.operator_step(t_ns)
        # SYNC last: on the lockstep bus every frame of t_n arbitrates by id (SYNC still goes first on the wire);
        # over a hub or a real interface send order is delivery order, so SYNC closes the step's frames and a DUT
        # process stepping on it sees step n's frames in step n, as the in-process DUT does
        sync, frame = self.sync.frame(t_ns)
        self._send_sync(self._sync_id, frame, self._sync_flags)
        return sync.counter

    def record_row(self, n: int, t_s: float, diag: Sequence[float] | None) -> None:
        self.traces.record(n, t_s, self.outputs, self.measured, diag)

    @property
    def rows(self) -> int:
        return self.traces.rows


class CompiledPlantSide:
    """The same step in one C call on the compiled bus; what the C defers goes to the reference's encoders, and the
    operator (plan-driven, a few frames a run) is called back between the sensor frames and SYNC."""

    compiled = True

    def __init__(self, network, binding, receiver: ActuatorReceiver, sources: Sequence[int], sensors: SensorChain,
                 publisher: SensorPublisher, operator_step: Callable[[int], None], sync: SyncSender,
                 traces: TraceRecorder):
        convention = sync.convention
        codec = convention.sync
        trace_arrays = (traces.time, traces.truth, traces.measured, traces.diag, len(traces.time),
                        len(traces.diag_names))
        if len(traces.truth_names) != len(binding.outputs):
            raise ValueError("the traces' truth columns are not the plant binding's outputs")
        self._kernel = _kernel.PlantSide(
            network.core, network.node_index("plant"), network.node_index("sync"),
            binding.outputs_address, len(binding.outputs),
            (binding.inputs_address, len(binding.inputs), receiver.compiled_accepted(), receiver.timeout_ns, receiver),
            sensors.compiled_channels(sources),
            publisher.compiled_messages(),
            (codec.frame_id, codec_flags(codec), codec.length, codec.compiled_rows, sync.counter),
            publisher.deferred_encode, convention.encode_sync, operator_step, network.refused, trace_arrays, binding)
        self.step = self._kernel.step
        self.record_row = self._kernel.record_row

    @property
    def rows(self) -> int:
        return self._kernel.rows


def plant_side_refusal(network, sensors: SensorChain) -> str | None:
    """Why the plant side runs in Python (None: compiled): it queues on the compiled bus and runs the sensor chain
    in C, so both must have a compiled form."""
    if network is None:
        return "the rig is on an external bus (the compiled plant side queues on the compiled lockstep bus)"
    if not network.compiled:
        return "the lockstep bus runs in Python (the compiled plant side queues on the compiled bus)"
    return sensors.compiled_refusal()

