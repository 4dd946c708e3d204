"""The SYNC and heartbeat conventions: each step the rig sends SYNC (rolling counter + virtual time, integer ns since
2000-01-01T00:00:00Z); the DUT answers with a Heartbeat echoing that counter once it has finished the step."""

from __future__ import annotations

import functools
from dataclasses import dataclass

from cantools.database.can import Database

from buscontract.codec import CodecError, MessageCodec
from buscontract.contract import load_database
from buscontract.e2e import next_counter

NS_PER_SECOND = 1_000_000_000
#: 2000-01-01T00:00:00Z as a Unix time in ns (python-can and BLF timestamps are Unix seconds).
EPOCH_UNIX_NS = 946_684_800 * NS_PER_SECOND
SYNC_MESSAGE = "Sync"
HEARTBEAT_MESSAGE = "Heartbeat"

_HEARTBEAT_SIGNALS = {
    "sync_counter": "HeartbeatSyncCounter",
    "ready": "HeartbeatReady",
    "enabled": "HeartbeatEnabled",
    "fault": "HeartbeatFault",
    "overrun": "HeartbeatOverrun",
}


def seconds_to_ns(seconds: float) -> int:
    """Seconds (a plan's float) to integer ns, rounded to the nearest ns."""
    return round(seconds * NS_PER_SECOND)


def ns_to_seconds(ns: int) -> float:
    """Integer ns to float seconds (correctly rounded)."""
    return ns / NS_PER_SECOND


def ns_to_unix(ns: int) -> float:
    """Virtual time (ns since 2000-01-01) as a Unix timestamp in seconds, for python-can messages and logs."""
    return (ns + EPOCH_UNIX_NS) / NS_PER_SECOND


def unix_to_ns(timestamp: float) -> int:
    """Virtual time of a python-can timestamp, rounded to the microsecond (what a float at ~1e9 s resolves)."""
    return round(timestamp * 1e6) * 1000 - EPOCH_UNIX_NS


@dataclass(frozen=True)
class Sync:
    counter: int
    time_ns: int


@dataclass(frozen=True)
class Heartbeat:
    sync_counter: int
    ready: bool = True
    enabled: bool = False
    fault: bool = False
    overrun: bool = False

    def answers(self, sync: Sync) -> bool:
        """True if this heartbeat closes the step that `sync` opened."""
        return self.sync_counter == sync.counter


class SyncConvention:
    """Encode and decode SYNC and Heartbeat frames of one database. Times travel as raw integers, so they are
    exact to the ns (a float of the physical value in seconds would not be beyond 2^53 ns ≈ 104 days)."""

    def __init__(self, database: Database) -> None:
        self.sync = MessageCodec(database.get_message_by_name(SYNC_MESSAGE))
        self.heartbeat = MessageCodec(database.get_message_by_name(HEARTBEAT_MESSAGE))
        if self.sync.signal_names != ("SyncCounter", "SyncTime"):
            raise CodecError(f"{SYNC_MESSAGE}: expected signals SyncCounter, SyncTime; got {self.sync.signal_names}")
        self._heartbeat_order = tuple(self.heartbeat.index(name) for name in _HEARTBEAT_SIGNALS.values())
        if sorted(self._heartbeat_order) != list(range(len(self.heartbeat.signal_names))):
            raise CodecError(f"{HEARTBEAT_MESSAGE}: expected signals {', '.join(_HEARTBEAT_SIGNALS.values())}")

    @classmethod
    @functools.lru_cache(maxsize=None)
    def for_robot(cls, robot: str) -> SyncConvention:
        return cls(load_database(robot))

    def encode_sync(self, counter: int, time_ns: int) -> bytes:
        return self.sync.encode_raw((counter, time_ns))

    def decode_sync(self, data: bytes) -> Sync:
        counter, time_ns = self.sync.decode_raw(data)
        return Sync(int(counter), int(time_ns))

    def encode_heartbeat(self, heartbeat: Heartbeat) -> bytes:
        fields = (heartbeat.sync_counter, heartbeat.ready, heartbeat.enabled, heartbeat.fault, heartbeat.overrun)
        raws = [0] * len(fields)
        for position, value in zip(self._heartbeat_order, fields):
            raws[position] = int(value)
        return self.heartbeat.encode_raw(raws)

    def decode_heartbeat(self, data: bytes) -> Heartbeat:
        raws = self.heartbeat.decode_raw(data)
        counter, ready, enabled, fault, overrun = (int(raws[position]) for position in self._heartbeat_order)
        return Heartbeat(counter, bool(ready), bool(enabled), bool(fault), bool(overrun))


class SyncSender:
    """The rig's SYNC source: one frame per step with the next rolling counter value."""

    def __init__(self, convention: SyncConvention, counter: int = 0) -> None:
        self.convention = convention
        self.counter = counter

    def frame(self, time_ns: int) -> tuple[Sync, bytes]:
        sync = Sync(self.counter, time_ns)
        self.counter = next_counter(self.counter)
        return sync, self.convention.encode_sync(sync.counter, sync.time_ns)


def receive_all(bus) -> list:
    """Every frame delivered to `bus` so far, oldest first: the rig's lockstep and SYNC-stepped buses hand them
    over at once (`drain()`); any other python-can bus is read until it has nothing more."""
    drain = getattr(bus, "drain", None)
    if drain is not None:
        return drain()
    messages = []
    while (message := bus.recv(0.0)) is not None:
        messages.append(message)
    return messages


class SyncStepper:
    """Drives a DUT node in its own process: reads the bus until the next SYNC frame, keeping every frame it
    reads for the node (`drain()`), so the node's step sees exactly what arrived up to that SYNC."""

    def __init__(self, bus, convention: SyncConvention) -> None:
        self.bus = bus
        self.convention = convention
        self._sync_id = convention.sync.frame_id
        self._buffer: list = []

    def wait_for_sync(self, timeout: float) -> Sync | None:
        """The next SYNC (None after `timeout` seconds of silence); frames before it stay buffered."""
        while True:
            message = self.bus.recv(timeout)
            if message is None:
                return None
            self._buffer.append(message)
            if message.arbitration_id == self._sync_id and not message.is_error_frame:
                return self.convention.decode_sync(bytes(message.data))

    def drain(self) -> list:
        messages, self._buffer = self._buffer, []
        return messages

    def send(self, message, timeout: float | None = None) -> None:
        self.bus.send(message, timeout)


def run_on_sync(node_factory, bus, robot: str, phase_ns: int, idle_timeout: float) -> int:
    """A DUT in its own process: build the node on a SyncStepper over `bus`, then step it on every SYNC (at the
    SYNC's virtual time + phase) until the rig falls silent for `idle_timeout` seconds; returns the steps made."""
    stepper = SyncStepper(bus, SyncConvention.for_robot(robot))
    node = node_factory(stepper)
    steps = 0
    while (sync := stepper.wait_for_sync(idle_timeout)) is not None:
        node.step(sync.time_ns + phase_ns)
        steps += 1
    return steps
