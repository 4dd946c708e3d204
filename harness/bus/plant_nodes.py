"""The plant side of the bus, driven by a SignalMapping: a sensor publisher that encodes measured plant outputs into
frames at each message's DBC cycle, and an actuator receiver that checks and decodes command frames into plant
inputs, with the command-timeout safe state of DESIGN.md §2."""
from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass
from typing import MutableSequence, Sequence

import can

from buscontract.codec import MessageCodec, codecs_for
from buscontract.contract import dbc_attribute
from buscontract.e2e import E2EChecker, E2ESender, FrameStatus
from buscontract.frames import ERROR, REMOTE, codec_flags, frame_io
from harness.bus.mapping import MappingError, MessageMapping, SignalMapping

log = logging.getLogger(__name__)
NS_PER_MS = 1_000_000


def _cycle_ns(codec: MessageCodec) -> tuple[int, int]:
    """(cycle, start offset) in ns from the DBC's GenMsgCycleTime and GenMsgStartDelayTime (ms)."""
    cycle = int(dbc_attribute(codec.message, "GenMsgCycleTime", 0) or 0)
    if cycle <= 0:
        raise MappingError(f"{codec.name}: a plant-side cyclic message needs a GenMsgCycleTime in the DBC")
    offset = int(dbc_attribute(codec.message, "GenMsgStartDelayTime", 0) or 0)
    return cycle * NS_PER_MS, offset * NS_PER_MS


def _indices(names: Sequence[str], available: Sequence[str], where: str) -> tuple[int, ...]:
    position = {name: i for i, name in enumerate(available)}
    missing = [n for n in names if n not in position]
    if missing:
        raise MappingError(f"{where}: plant variable(s) {', '.join(missing)} not among {', '.join(available)}")
    return tuple(position[n] for n in names)


@dataclass
class _Published:
    codec: MessageCodec
    sender: E2ESender
    sources: tuple[int, ...]
    cycle_ns: int
    offset_ns: int
    arbitration_id: int
    flags: int


class SensorPublisher:
    """Each step, sends every sensor frame that is due, from `values` (the measured channels, updated in place by
    the runner). A NaN value is a dropout: that signal carries its DBC not-available raw value."""

    def __init__(self, bus: can.BusABC, mapping: SignalMapping, channels: Sequence[str], values: Sequence[float]):
        self.bus = bus
        self._send_frame, _ = frame_io(bus)
        self.values = values
        codecs = codecs_for(mapping.contract)
        self._messages = []
        for message in mapping.sensors:
            codec = codecs[message.message]
            cycle, offset = _cycle_ns(codec)
            sources = _indices(list(message.signals.values()), channels, f"{mapping.source}: {message.message}")
            self._messages.append(_Published(codec, E2ESender(codec), sources, cycle, offset, codec.frame_id,
                                             codec_flags(codec)))
        self.sent = Counter()

    def step(self, now_ns: int) -> None:
        values = self.values
        for published in self._messages:
            if (now_ns - published.offset_ns) % published.cycle_ns:
                continue
            physical = [values[i] for i in published.sources]
            data = _encode(published, physical)
            self._send_frame(published.arbitration_id, data, published.flags)
            self.sent[published.codec.name] += 1


    def compiled_messages(self) -> tuple:
        """Every published message as harness._kernel.PlantSide takes it: (id, flags, length, cycle_ns, offset_ns,
        measured channel of each data signal, signal rows, counter index, checksum index, checksum byte, data id
        register, next counter); -1 where there is no counter or checksum."""
        rows = []
        for published in self._messages:
            layout, codec = published.sender.layout, published.codec
            rows.append((published.arbitration_id, published.flags, codec.length, published.cycle_ns,
                         published.offset_ns, published.sources, codec.compiled_rows, *layout.compiled_positions,
                         layout.data_id_register, published.sender.counter))
        return tuple(rows)

    def deferred_encode(self, index: int, physical: Sequence[float], counter: int) -> bytes:
        """The frame the compiled publisher leaves to this reference (a dropout, a value its codec defers): message
        `index` of `compiled_messages` with E2E counter `counter`."""
        published = self._messages[index]
        published.sender.counter = counter
        return _encode(published, list(physical))


def _encode(published: _Published, physical: list[float]) -> bytes:
    if all(v == v for v in physical):  # no NaN: the fast path
        return published.sender.encode(physical)
    return _encode_with_dropout(published.codec, published.sender, physical)


def _encode_with_dropout(codec: MessageCodec, sender: E2ESender, physical: list[float]) -> bytes:
    """Raw encoding with the not-available raw value for every NaN signal (counter and checksum still managed)."""
    layouts = {layout.name: layout for layout in codec.layouts}
    raws = []
    for name, value in zip(sender.data_signals, physical):
        layout = layouts[name]
        if math.isnan(value):
            raws.append(layout.not_available)
        else:
            raw = round((value - layout.offset) / layout.scale)
            raws.append(min(max(raw, layout.raw_min), layout.raw_max))
    return sender.encode_raw(raws)


@dataclass
class _Accepted:
    codec: MessageCodec
    checker: E2EChecker
    targets: tuple[int, ...]
    data_positions: tuple[int, ...]
    cycle_ns: int


class ActuatorReceiver:
    """Each step, takes the command frames delivered so far: checked (counter, checksum, length) ones become plant
    inputs in `inputs` (a buffer the runner writes to the plant); rejected ones are counted and logged. With no
    valid command for `timeout_cycles` cycles the inputs are held at plant outputs or set to constants (the safe
    state: hold the pressures, engage the brakes) until valid commands return; each such episode counts as one
    command timeout."""

    def __init__(self, bus: can.BusABC, mapping: SignalMapping, parameters: dict[str, float],
                 input_names: Sequence[str], inputs: MutableSequence[float],
                 output_names: Sequence[str], outputs: Sequence[float]):
        self.bus = bus
        _, self._drain_frames = frame_io(bus)
        self.inputs = inputs
        self.outputs = outputs
        codecs = codecs_for(mapping.contract)
        self._accepted: dict[int, _Accepted] = {}
        for message in mapping.actuators_for(parameters):
            self._accepted[codecs[message.message].frame_id] = self._accept(codecs[message.message], message,
                                                                          input_names, mapping.source)
        if not self._accepted:
            raise MappingError(f"{mapping.source}: no actuator message is active for parameters {parameters}")
        self.cycle_ns = min(a.cycle_ns for a in self._accepted.values())
        self.timeout_ns = mapping.timeout_cycles * self.cycle_ns
        held = [name for name in mapping.hold if name in input_names and self._commands(name)]
        self._hold_targets = _indices(held, input_names, f"{mapping.source}: safe_state.hold")
        self._hold_sources = _indices([mapping.hold[n] for n in held], output_names, f"{mapping.source}: safe_state")
        constant = [name for name in mapping.set_to if name in input_names and self._commands(name)]
        self._set_targets = _indices(constant, input_names, f"{mapping.source}: safe_state.set")
        self._set_values = [mapping.set_to[name] for name in constant]
        self.last_valid_ns: int | None = None
        self.in_safe_state = False
        self.command_timeouts = 0
        self.rejected: Counter = Counter()   # (message, status) -> frames refused
        self.lost: Counter = Counter()       # message -> frames missing by the counter (not received at all)
        self.applied = 0                     # frames this Python decoded (the compiled receiver's deferred ones too)
        self.excused = False                 # the rig's e-stop holds the plant: a DUT that stops commanding obeys it
        self._by_index = list(self._accepted.values())

    def _accept(self, codec: MessageCodec, message: MessageMapping, input_names: Sequence[str],
                source: str) -> _Accepted:
        checker = E2EChecker(codec)
        data_positions = tuple(codec.index(signal) for signal in message.signals)
        targets = _indices(list(message.signals.values()), input_names, f"{source}: {message.message}")
        cycle = int(dbc_attribute(codec.message, "GenMsgCycleTime", 0) or 0) * NS_PER_MS
        return _Accepted(codec, checker, targets, data_positions, cycle or NS_PER_MS)

    def _commands(self, input_name: str) -> bool:
        return any(input_name in a.codec.signal_names for a in self._accepted.values())

    def step(self, now_ns: int) -> None:
        for arbitration_id, flags, data in self._drain_frames():
            accepted = self._accepted.get(arbitration_id)
            if accepted is None or flags & (ERROR | REMOTE):
                continue
            self._apply(accepted, data, now_ns)
        self._watch_timeout(now_ns)

    def _apply(self, accepted: _Accepted, data: bytes, now_ns: int) -> None:
        check = accepted.checker.check(data)
        if not check.usable:
            self._rejected(accepted, check.status.value, now_ns)
            return
        if check.status is FrameStatus.LOST:
            self.lost[accepted.codec.name] += check.lost
        self._decoded(accepted, data)
        self.last_valid_ns = now_ns
        self.in_safe_state = False

    def _rejected(self, accepted: _Accepted, status: str, now_ns: int) -> None:
        self.rejected[(accepted.codec.name, status)] += 1
        log.warning("t=%.6f s: %s frame rejected (%s)", now_ns / 1e9, accepted.codec.name, status)

    def _decoded(self, accepted: _Accepted, data: bytes) -> None:
        values = accepted.codec.decode(data)
        for target, position in zip(accepted.targets, accepted.data_positions):
            self.inputs[target] = values[position]
        self.applied += 1

    def _watch_timeout(self, now_ns: int) -> None:
        reference = self.last_valid_ns if self.last_valid_ns is not None else 0
        if now_ns - reference < self.timeout_ns:
            return
        if not self.in_safe_state:
            self.in_safe_state = True
            self.enter_safe_state(now_ns)

    # --- the compiled receiver's view (harness._kernel.PlantSide): its configuration and its rare events -----

    def compiled_accepted(self) -> tuple:
        """Every accepted command message as harness._kernel.PlantSide takes it: (id, length, signal rows,
        counter index, checksum byte, data id register, last counter seen or -1, plant inputs, signal positions);
        -1 where there is no counter or checksum."""
        rows = []
        for frame_id, accepted in self._accepted.items():
            layout, codec = accepted.checker.layout, accepted.codec
            last = accepted.checker.last_counter
            counter_index, _, crc_byte = layout.compiled_positions
            rows.append((frame_id, codec.length, codec.compiled_rows, counter_index, crc_byte,
                         layout.data_id_register, -1 if last is None else last,
                         accepted.targets, accepted.data_positions))
        return tuple(rows)

    def note_rejected(self, index: int, status: str, now_ns: int) -> None:
        """The compiled receiver refused a frame of accepted message `index` (its FrameStatus value)."""
        self._rejected(self._by_index[index], status, now_ns)

    def note_lost(self, index: int, lost: int) -> None:
        self.lost[self._by_index[index].codec.name] += lost

    def deferred_apply(self, index: int, data: bytes) -> None:
        """A checked frame whose values the compiled receiver leaves to the reference's decode."""
        self._decoded(self._by_index[index], data)

    def enter_safe_state(self, now_ns: int) -> None:
        """No valid command for the timeout: hold the plant at its outputs (counted once per episode, unless the
        rig's e-stop is pressed: the contract tells the DUT to stop commanding then)."""
        if not self.excused:
            self.command_timeouts += 1
            log.warning("t=%.6f s: no valid command for %d cycles: plant held in its safe state", now_ns / 1e9,
                        self.timeout_ns // self.cycle_ns)
        for target, value in self.safe_values():
            self.inputs[target] = value

    def safe_values(self) -> list[tuple[int, float]]:
        """The safe state as (plant input, value) pairs now: held inputs at their plant outputs, the others at
        their constants (the mapping's `[safe_state]`)."""
        held = [(target, self.outputs[source]) for target, source in zip(self._hold_targets, self._hold_sources)]
        return held + list(zip(self._set_targets, self._set_values))

    @property
    def command_ids(self) -> list[int]:
        """The frame ids of the active command messages."""
        return list(self._accepted)

    def command_inputs(self) -> dict[str, int]:
        """Each data signal of the active command messages -> the plant input (its index) it sets."""
        return {accepted.codec.signal_names[position]: target for accepted in self._accepted.values()
                for target, position in zip(accepted.targets, accepted.data_positions)}
