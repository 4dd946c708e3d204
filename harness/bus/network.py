"""The lockstep CAN medium: an event-driven model of one bus in integer virtual nanoseconds.

Each frame occupies the wire for its real length at the configured bitrate, pending frames win arbitration by id
(lowest first, FIFO within one node and id), a frame is delivered when its transmission ends, and every receiver
gets the same message object (never mutate a received message). Bit errors cost an error frame and a
retransmission and drive each node's fault confinement (harness.bus.confinement). Bus faults act where they would
in hardware: on the sender's side before arbitration, or on the wire.

With `compiled=True` a bus without wire faults runs in C (harness/kernel/bus.c: the same queueing, arbitration,
exact timing, delivery and statistics, logging straight into a BLF recorder); the frames a sender fault targets
come back here to pass the faults (`_faulted_submit`) and go on to the C queue. This Python model is its
reference, and the only model of the wire faults and fault confinement.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Iterable, Protocol

import can

from buscontract.frames import frame_flags, frame_message
from harness import _kernel
from harness.bus import registry
from harness.bus.confinement import RECESSIVE_BITS_PER_SEQUENCE, ErrorCounters, ErrorState
from harness.bus.deliveries import stamped_message
from harness.bus.stats import BusStatistics
from harness.bus.timing import FrameTiming
from harness.bus.vtime import timestamp_of

ERROR_FRAME_BITS = 14      # 6-bit error flag + 8-bit error delimiter (superposition ignored)
INTERMISSION_BITS = 3
SUSPEND_TRANSMISSION_BITS = 8
TX_QUEUE_LIMIT = 256        # frames a node's controller holds before it refuses more


class WireFault(Protocol):
    """A fault acting on the wire during a transmission attempt (e.g. bit errors)."""

    def bit_error_position(self, node: str, message: can.Message, bits: int, now_ns: int) -> int | None: ...


class SendFault(Protocol):
    """A fault acting on the sender's side: returns the frames (with extra delay in ns) that reach arbitration."""

    def on_send(self, node: str, message: can.Message, now_ns: int) -> list[tuple[can.Message, int]]: ...


class FloodSource(Protocol):
    """A babbling node: wants a frame on the bus whenever its window is open."""

    node: str

    def next_time(self, t_ns: int) -> int | None: ...

    def frame(self) -> can.Message: ...


class _Pending:
    """A frame queued in a node's controller (slots: one is made per frame)."""

    __slots__ = ("ready_ns", "arbitration_id", "sequence", "node", "message", "enqueued_ns")

    def __init__(self, ready_ns: int, arbitration_id: int, sequence: int, node: "_Node", message: can.Message,
                 enqueued_ns: int):
        self.ready_ns, self.arbitration_id, self.sequence = ready_ns, arbitration_id, sequence
        self.node, self.message, self.enqueued_ns = node, message, enqueued_ns


class _Attempt:
    __slots__ = ("pending", "start_ns", "end_ns", "failed")

    def __init__(self, pending: _Pending, start_ns: int, end_ns: int, failed: bool):
        self.pending, self.start_ns, self.end_ns, self.failed = pending, start_ns, end_ns, failed


@dataclass
class _Node:
    name: str
    receive_own_messages: bool = False
    rx: deque = field(default_factory=deque)
    counters: ErrorCounters = field(default_factory=ErrorCounters)
    queued: int = 0
    tx_refused: int = 0
    suspended_until_ns: int = 0
    index: int = -1                        # its node on the compiled bus


class CompiledBusError(ValueError):
    """What the compiled bus does not model (faults, the worst-case stuffing mode, a listener other than a BLF
    recorder): such a run takes the Python model instead, and says so in `timing.path`."""


class _CompiledListeners(list):
    """A compiled bus's listeners: BLF recorders only, which the bus then writes into from C."""

    def __init__(self, core):
        super().__init__()
        self._core = core

    def append(self, listener) -> None:
        from harness import _blf

        writer = getattr(listener, "_writer", None)
        if not isinstance(writer, _blf.BlfWriter):
            raise CompiledBusError(f"the compiled lockstep bus logs into a BLF recorder only, not {listener!r}")
        self._core.record_to(writer)
        super().append(listener)


class LockstepNetwork:
    """One simulated CAN bus. The runner advances it with `advance(until_ns)`; nodes send and receive through
    `LockstepBus` endpoints created by `attach(name)`, or with a `name`, by python-can's `riglockstep` interface
    (`can.Bus(interface="riglockstep", channel=name)`) while the network is open.

    `bitrate` is the nominal (arbitration) rate in bit/s: classic frames, FD frames without bit-rate switch, and
    the arbitration and ACK..intermission fields of FD frames with it run at it, as do error frames and bus-off
    recovery. `data_bitrate` (bit/s, None = `bitrate`) is the FD data phase rate (from the bit after BRS through
    the CRC delimiter), used only for frames with `bitrate_switch`.
    """

    def __init__(self, bitrate: int = 1_000_000, data_bitrate: int | None = None, exact_stuffing: bool = True,
                 send_faults: Iterable[SendFault] = (), wire_faults: Iterable[WireFault] = (),
                 floods: Iterable[FloodSource] = (), load_window_ns: int = 10_000_000, channel: int = 1,
                 name: str | None = None, compiled: bool = False):
        self.timing = FrameTiming(bitrate, data_bitrate, exact=exact_stuffing)
        self.channel = channel  # the channel number frames carry in logs (BLF stores numbers, not names)
        self.now_ns = 0
        self.bus_free_ns = 0
        self.nodes: dict[str, _Node] = {}
        self.send_faults = list(send_faults)
        self.wire_faults = list(wire_faults)
        self.floods = list(floods)
        self.listeners: list[Callable[[can.Message], None]] = []
        self._stats = BusStatistics(load_window_ns)
        self._pending: list[_Pending] = []
        self._healthy = True   # no node has a non-zero error counter: the confinement bookkeeping can be skipped
        self._endpoints: list = []
        self._in_flight: _Attempt | None = None
        self._sequence = 0
        self._core = None
        if compiled:
            why = compiled_refusal(self.send_faults, self.wire_faults, self.floods, exact_stuffing)
            if why:
                raise CompiledBusError(f"the compiled lockstep bus: {why}")
            self._core = _kernel.Bus(float(bitrate), float(self.timing.data_bitrate), load_window_ns, channel)
            self.listeners = _CompiledListeners(self._core)
            self._names_by_index: dict[int, str] = {}
        self.name = name
        if name is not None:
            registry.register(name, self)

    @property
    def compiled(self) -> bool:
        return self._core is not None

    @property
    def core(self) -> "_kernel.Bus":
        """The compiled bus (harness._kernel.Bus) for the kernel's other parts to queue on; compiled buses only."""
        if self._core is None:
            raise CompiledBusError("the lockstep bus runs in Python: it has no compiled core")
        return self._core

    def node_index(self, name: str) -> int:
        """A node's index on the compiled bus (-1 on the Python model)."""
        return self.nodes[name].index

    @property
    def stats(self) -> BusStatistics:
        """The run's bus statistics (from the compiled bus, when it runs one)."""
        if self._core is None:
            return self._stats
        frames, last_end, busy, latencies = self._core.statistics()
        stats = BusStatistics(self._stats.window_ns, frames=frames, last_end_ns=last_end)
        stats.busy_by_window.update(busy)
        for arbitration_id, latency in latencies:
            stats.latencies_ns[arbitration_id].append(latency)
        return stats

    # --- topology ----------------------------------------------------------------------------------------

    def attach(self, name: str, receive_own_messages: bool = False) -> "LockstepBus":
        from harness.bus.lockstep import LockstepBus

        self.add_node(name, receive_own_messages)
        return self.add_endpoint(LockstepBus(channel=name, network=self))

    def add_node(self, name: str, receive_own_messages: bool = False) -> None:
        """A node on the wire, before its endpoint exists (`attach` does both; the riglockstep plugin needs both)."""
        if name in self.nodes:
            raise ValueError(f"lockstep bus: a node named {name!r} is already attached")
        self.nodes[name] = node = _Node(name, receive_own_messages)
        if self._core is not None:
            node.index = self._core.add_node(receive_own_messages)
            self._names_by_index[node.index] = name
            if self.send_faults:
                self._core.send_faults(self._fault_targets(), self._faulted_submit)

    def add_endpoint(self, endpoint):
        """Remember an endpoint so `close` shuts it down; returns it."""
        self._endpoints.append(endpoint)
        return endpoint

    def free_node_name(self, prefix: str = "node") -> str:
        n = 1
        while f"{prefix}{n}" in self.nodes:
            n += 1
        return f"{prefix}{n}"

    def close(self) -> None:
        """Shut every endpoint down (the end of a run) and stop being reachable by name."""
        for endpoint in self._endpoints:
            endpoint.shutdown()
        self._endpoints.clear()
        if self.name is not None:
            registry.unregister(self.name, self)

    def detach(self, name: str) -> None:
        node = self.nodes.pop(name, None)
        if node is not None:
            # its queued frames go; one already on the wire finishes (the bus is busy until its end)
            flying = self._in_flight.pending if self._in_flight is not None else None
            self._pending = [p for p in self._pending if p.node is not node or p is flying]
            if self._core is not None:
                self._core.detach(node.index)

    def error_state(self, name: str) -> ErrorState:
        return self.nodes[name].counters.state

    # --- sending -----------------------------------------------------------------------------------------

    def submit(self, name: str, message: can.Message) -> bool:
        """Queue a frame from node `name` at the current virtual time; False if its controller refused it."""
        node = self.nodes[name]
        if self._core is not None:
            accepted = self._core.submit(node.index, message.arbitration_id, frame_flags(message), message.dlc,
                                         message.data)
            node.tx_refused += not accepted
            return accepted
        if not self.send_faults:
            return self._enqueue(node, message, self.now_ns)
        accepted = True
        for msg, delay in self._offered(name, message):
            accepted &= self._enqueue(node, msg, self.now_ns + delay)
        return accepted

    def _offered(self, name: str, message: can.Message) -> list[tuple[can.Message, int]]:
        """What the sender faults make of a frame node `name` sends now: frames, each with its delay in ns."""
        offered = [(message, 0)]
        for fault in self.send_faults:
            offered = [out for msg, delay in offered for out in _delayed(fault.on_send(name, msg, self.now_ns), delay)]
        return offered

    def _fault_targets(self) -> tuple[tuple[int, int], ...]:
        """The (node index, id) pairs (-1: any) whose frames the compiled bus hands to `_faulted_submit`: every
        frame some sender fault could act on (the others pass every fault unchanged, drawing nothing)."""
        rows = []
        for fault in self.send_faults:
            target = fault.target
            if target.node is not None and target.node not in self.nodes:
                continue                    # not attached yet: the table is rebuilt when it is
            node = -1 if target.node is None else self.nodes[target.node].index
            rows += [(node, frame_id) for frame_id in ([-1] if target.ids is None else sorted(target.ids))]
        return tuple(rows)

    @staticmethod
    def queue_full(name: str, arbitration_id: int) -> can.CanOperationError:
        """What node `name`'s endpoint raises when its controller's transmit queue refuses a frame."""
        return can.CanOperationError(f"lockstep:{name}: transmit queue full, frame 0x{arbitration_id:X} refused")

    def refused(self, index: int, arbitration_id: int) -> None:
        """A compiled sender's frame the queue of node `index` refused: raise what its endpoint raises."""
        raise self.queue_full(self._names_by_index[index], arbitration_id)

    def _faulted_submit(self, index: int, arbitration_id: int, flags: int, dlc: int, data: bytes) -> bool:
        """A frame the compiled bus holds back for the sender faults: through them, then onto the C queue with
        each one's delay."""
        message = frame_message(arbitration_id, data, flags)
        message.dlc = dlc                   # a remote frame's dlc is not its data's length
        accepted = True
        for msg, delay in self._offered(self._names_by_index[index], message):
            accepted &= self._core.submit_at(index, msg.arbitration_id, frame_flags(msg), msg.dlc, bytes(msg.data),
                                             self.now_ns + delay)
        return accepted

    def submit_frame(self, name: str, arbitration_id: int, flags: int, data: bytes) -> bool:
        """`submit` of a frame given as id, flags (buscontract.frames) and payload; no can.Message on the compiled
        bus."""
        if self._core is None:
            return self.submit(name, frame_message(arbitration_id, data, flags))
        node = self.nodes[name]
        accepted = self._core.submit(node.index, arbitration_id, flags, len(data), data)
        node.tx_refused += not accepted
        return accepted

    def _enqueue(self, node: _Node, message: can.Message, ready_ns: int) -> bool:
        if node.queued >= TX_QUEUE_LIMIT:
            node.tx_refused += 1
            return False
        self._sequence += 1
        self._pending.append(_Pending(ready_ns, message.arbitration_id, self._sequence, node, message, self.now_ns))
        node.queued += 1
        return True

    # --- the timing model --------------------------------------------------------------------------------

    def advance(self, until_ns: int) -> None:
        """Run the bus up to virtual time `until_ns`: every frame whose transmission ends by then is delivered;
        a frame still on the wire stays in flight (its outcome was decided when it started)."""
        if self._core is not None:
            self._core.advance(until_ns)
            self.now_ns, self.bus_free_ns = self._core.now_ns, self._core.bus_free_ns
            return
        while True:
            if self._in_flight is not None:
                if self._in_flight.end_ns > until_ns:
                    break
                self._complete(self._in_flight)
                self._in_flight = None
                continue
            start = self._next_start()
            if start is None or start >= until_ns:
                break
            self._idle_until(start)
            winner = self._arbitrate(start)
            if winner is None:  # only a recovering node was due and rounding left it a nanosecond short
                self.bus_free_ns = start + 1
                continue
            self._in_flight = self._begin(winner, start)
        self.now_ns = max(self.now_ns, until_ns)
        if self._in_flight is None:
            self._idle_until(until_ns)

    def _next_start(self) -> int | None:
        """When the bus can next start a frame: when it is free and some frame is ready."""
        if self.floods:
            self._refill_floods()
        earliest = None
        for pending in self._pending:
            node = pending.node
            ready = pending.ready_ns if pending.ready_ns > node.suspended_until_ns else node.suspended_until_ns
            if not node.counters.can_transmit:
                ready = max(ready, self._recovery_time(node))  # it may start once an idle bus has recovered it
            if earliest is None or ready < earliest:
                earliest = ready
        if earliest is None:
            return None
        return earliest if earliest > self.bus_free_ns else self.bus_free_ns

    def _refill_floods(self) -> None:
        """A babbling node always has its next frame queued while its window is open."""
        for flood in self.floods:
            node = self.nodes.setdefault(flood.node, _Node(flood.node))
            if node.queued:
                continue
            ready = flood.next_time(max(self.bus_free_ns, self.now_ns))
            if ready is not None:
                self._enqueue(node, flood.frame(), ready)

    def _arbitrate(self, start: int) -> _Pending:
        """The lowest id (then the oldest frame) among the frames ready at `start`."""
        best = None
        for pending in self._pending:
            node = pending.node
            if pending.ready_ns <= start and node.suspended_until_ns <= start and node.counters.can_transmit and (
                    best is None or pending.arbitration_id < best.arbitration_id
                    or (pending.arbitration_id == best.arbitration_id and pending.sequence < best.sequence)):
                best = pending
        return best

    def _begin(self, pending: _Pending, start: int) -> _Attempt:
        """Start a transmission attempt: decide on the wire faults now, finish it at its end time."""
        bits, duration_ns = self.timing.frame(pending.message)
        if not self.wire_faults:
            return _Attempt(pending, start, start + duration_ns, False)
        for fault in self.wire_faults:
            error_bit = fault.bit_error_position(pending.node.name, pending.message, bits, start)
            if error_bit is not None:
                if pending.message.is_fd and pending.message.bitrate_switch:   # the error flag: nominal rate again
                    end = start + round(self.timing.elapsed_ns(pending.message, error_bit)
                                        + ERROR_FRAME_BITS * self.timing.bit_ns)
                else:
                    end = start + round((error_bit + ERROR_FRAME_BITS) * self.timing.bit_ns)
                return _Attempt(pending, start, end, failed=True)
        return _Attempt(pending, start, start + duration_ns, failed=False)

    def _complete(self, attempt: _Attempt) -> None:
        if attempt.failed:
            self._complete_error(attempt)
        else:
            self._complete_frame(attempt)
        self.bus_free_ns = attempt.end_ns + round(INTERMISSION_BITS * self.timing.bit_ns)

    def _complete_frame(self, attempt: _Attempt) -> None:
        pending, end = attempt.pending, attempt.end_ns
        node, message = pending.node, pending.message
        self._remove(pending)
        delivered = self._delivered_copy(message, end, self.channel)
        for other in self.nodes.values():
            if other is not node or node.receive_own_messages:
                other.rx.append(delivered)
        if not self._healthy:  # error counters move only once some node has seen an error
            node.counters.transmit_success(end)
            for other in self.nodes.values():
                if other is not node:
                    other.counters.receive_success(end)
            self._frame_ended(end)  # ACK delimiter + EOF + intermission: 11 recessive bits
            self._healthy = all(n.counters.tec == 0 and n.counters.rec == 0 and n.counters.can_transmit
                                for n in self.nodes.values())
        self._stats.frame(attempt.start_ns, end, message.arbitration_id, end - pending.enqueued_ns)
        for listener in self.listeners:
            listener(delivered)

    def _complete_error(self, attempt: _Attempt) -> None:
        pending, end = attempt.pending, attempt.end_ns
        node = pending.node
        self._healthy = False
        was_passive = node.counters.state is ErrorState.PASSIVE
        node.counters.transmit_error(end)
        for other in self.nodes.values():
            if other is not node:
                other.counters.receive_error(end)
        self._stats.error_frame(attempt.start_ns, end, pending.message.arbitration_id, node.name)
        error_frame = can.Message(timestamp=timestamp_of(end), arbitration_id=pending.message.arbitration_id,
                                  is_error_frame=True, is_extended_id=pending.message.is_extended_id,
                                  channel=self.channel, dlc=0, check=False)
        for listener in self.listeners:
            listener(error_frame)
        if was_passive:
            intermission = round(INTERMISSION_BITS * self.timing.bit_ns)
            node.suspended_until_ns = end + intermission + round(SUSPEND_TRANSMISSION_BITS * self.timing.bit_ns)
        if node.counters.state is ErrorState.BUS_OFF:
            self._stats.bus_off(node.name, end)
        self._frame_ended(end, exclude=node)

    def _remove(self, pending: _Pending) -> None:
        self._pending.remove(pending)
        pending.node.queued -= 1

    @staticmethod
    def _delivered_copy(message: can.Message, end_ns: int, channel: int) -> can.Message:
        """The one message every receiver shares: the sender's frame (its data object too) stamped with its end of
        transmission."""
        return stamped_message(end_ns, message.arbitration_id, frame_flags(message), message.dlc, message.data,
                               channel)

    # --- bus-off recovery --------------------------------------------------------------------------------

    def _idle_until(self, t_ns: int) -> None:
        """Idle wire from bus_free to t: recessive bits count towards bus-off recovery, which happens at the
        exact nanosecond the 128th run of 11 recessive bits completes."""
        if t_ns <= self.bus_free_ns:
            return
        bit_ns = self.timing.bit_ns
        idle_bits = (t_ns - self.bus_free_ns) / bit_ns
        for node in self.nodes.values():
            counters = node.counters
            if counters.state is ErrorState.BUS_OFF:
                needed = counters.bits_to_recovery()
                if counters.observe_idle(idle_bits):
                    self._recovered(node, self.bus_free_ns + round(needed * bit_ns))
        self.bus_free_ns = t_ns

    def _frame_ended(self, end_ns: int, exclude: _Node | None = None) -> None:
        for node in self.nodes.values():
            if node is not exclude and node.counters.observe_frame_end():
                self._recovered(node, end_ns)

    def _recovered(self, node: _Node, t_ns: int) -> None:
        node.counters.recover(t_ns)
        node.suspended_until_ns = max(node.suspended_until_ns, t_ns)
        self._stats.recovered(node.name, t_ns)

    def _recovery_time(self, node: _Node) -> int:
        """When a bus-off node would recover if the bus stayed idle from now."""
        return self.bus_free_ns + round(node.counters.bits_to_recovery() * self.timing.bit_ns)


def compiled_refusal(send_faults, wire_faults, floods, exact_stuffing: bool) -> str | None:
    """Why a bus cannot run compiled, or None (the sender faults act on the compiled bus's frames in Python)."""
    if wire_faults or floods:
        return "wire faults and fault confinement (bit errors, a babbling node) are modelled in Python only"
    if not exact_stuffing:
        return "the worst-case stuffing mode is modelled in Python only"
    return None


def _delayed(frames: list[tuple[can.Message, int]], extra_ns: int) -> list[tuple[can.Message, int]]:
    return [(message, delay + extra_ns) for message, delay in frames]
