"""The SYNC and heartbeat conventions: each step the rig sends SYNC (rolling counter + virtual time, integer ns since
2000-01-01T00:00:00Z) after that step's other frames; the DUT answers with a Heartbeat echoing that counter once it
has finished the step. Before its first SYNC a DUT process announces itself (a not-ready Heartbeat and its Version)."""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

from cantools.database.can import Database

from buscontract.codec import CodecError, MessageCodec
from buscontract.contract import contract_version, load_database
from buscontract.e2e import next_counter

NS_PER_SECOND = 1_000_000_000
#: 2000-01-01T00:00:00Z as a Unix time in ns (python-can and BLF timestamps are Unix seconds).
EPOCH_UNIX_NS = 946_684_800 * NS_PER_SECOND
SYNC_MESSAGE = "Sync"
HEARTBEAT_MESSAGE = "Heartbeat"
VERSION_MESSAGE = "Version"
ANNOUNCE_PERIOD = 0.1               # s: a DUT process repeats its announcement this often until its first SYNC

_HEARTBEAT_SIGNALS = {
    "sync_counter": "HeartbeatSyncCounter",
    "ready": "HeartbeatReady",
    "enabled": "HeartbeatEnabled",
    "fault": "HeartbeatFault",
    "overrun": "HeartbeatOverrun",
}
_VERSION_SIGNALS = ("ContractMajor", "ContractMinor", "SoftwareMajor", "SoftwareMinor", "SoftwarePatch",
                    "SoftwareBuild")
_NOT_AVAILABLE = 0xFF               # a Version field's not-available raw value (SoftwareBuild: 0xFFFFFF)


class JoinTimeout(RuntimeError):
    """A DUT process announced itself for its whole join timeout and no SYNC came."""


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
        """True if this heartbeat closes the step that `sync` opened (an announcement, not ready, closes none)."""
        return self.ready and self.sync_counter == sync.counter


@dataclass(frozen=True)
class DutVersion:
    """What a DUT's Version frame says: the contract (major, minor) it was built against (None: not available)
    and its software version."""

    contract: tuple[int, int] | None
    software: tuple[int, int, int]
    build: int = 0

    @property
    def software_text(self) -> str:
        """`major.minor.patch`, with `+<build>` (hex) when the build id is set."""
        text = ".".join(str(v) for v in self.software)
        return text + (f"+{self.build:x}" if self.build else "")

    @property
    def contract_text(self) -> str | None:
        return None if self.contract is None else f"{self.contract[0]}.{self.contract[1]}"


class SyncConvention:
    """Encode and decode SYNC and Heartbeat frames of one database. Times travel as raw integers, so they are
    exact to the ns (a float of the physical value in seconds would not be beyond 2^53 ns ≈ 104 days)."""

    def __init__(self, database: Database) -> None:
        self.sync = MessageCodec(database.get_message_by_name(SYNC_MESSAGE))
        self.heartbeat = MessageCodec(database.get_message_by_name(HEARTBEAT_MESSAGE))
        self.version = MessageCodec(database.get_message_by_name(VERSION_MESSAGE))
        self.contract_version = contract_version(database)
        if self.sync.signal_names != ("SyncCounter", "SyncTime"):
            raise CodecError(f"{SYNC_MESSAGE}: expected signals SyncCounter, SyncTime; got {self.sync.signal_names}")
        self._heartbeat_order = tuple(self.heartbeat.index(name) for name in _HEARTBEAT_SIGNALS.values())
        if sorted(self._heartbeat_order) != list(range(len(self.heartbeat.signal_names))):
            raise CodecError(f"{HEARTBEAT_MESSAGE}: expected signals {', '.join(_HEARTBEAT_SIGNALS.values())}")
        if self.version.signal_names != _VERSION_SIGNALS:
            raise CodecError(f"{VERSION_MESSAGE}: expected signals {', '.join(_VERSION_SIGNALS)}; "
                             f"got {self.version.signal_names}")
        self._ready_heartbeats: dict[tuple[int, bool, bool], bytes] = {}

    @classmethod
    @functools.lru_cache(maxsize=None)
    def for_robot(cls, contract: str) -> SyncConvention:
        """The convention of a contract key (a packaged contract's name or a main-bus DBC path)."""
        return cls(load_database(contract))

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

    def ready_heartbeat(self, counter: int, enabled: bool, fault: bool) -> bytes:
        """The payload of a running DUT's heartbeat (ready, no overrun), the one a node sends every step: there are
        only 64 of them, so each is encoded once."""
        key = (counter, enabled, fault)
        payload = self._ready_heartbeats.get(key)
        if payload is None:
            heartbeat = Heartbeat(counter, ready=True, enabled=enabled, fault=fault)
            payload = self._ready_heartbeats[key] = self.encode_heartbeat(heartbeat)
        return payload

    def decode_heartbeat(self, data: bytes) -> Heartbeat:
        raws = self.heartbeat.decode_raw(data)
        counter, ready, enabled, fault, overrun = (int(raws[position]) for position in self._heartbeat_order)
        return Heartbeat(counter, bool(ready), bool(enabled), bool(fault), bool(overrun))

    def encode_version(self, version: DutVersion) -> bytes:
        contract = version.contract or (_NOT_AVAILABLE, _NOT_AVAILABLE)
        return self.version.encode_raw((*contract, *version.software, version.build))

    def decode_version(self, data: bytes) -> DutVersion:
        major, minor, *software, build = (int(raw) for raw in self.version.decode_raw(data))
        contract = None if _NOT_AVAILABLE in (major, minor) else (major, minor)
        return DutVersion(contract, tuple(software), build)  # type: ignore[arg-type]

    def announcement(self, node) -> list[tuple[int, bytes]]:
        """What a DUT process sends until its first SYNC: a Heartbeat that is not ready (it closes no step) and its
        Version — the node's `version` (software, optionally with a fourth build field) and `contract_version`
        (default: the version of the contract loaded here)."""
        version = tuple(int(v) for v in (getattr(node, "version", None) or ()))
        software, build = (version + (0, 0, 0))[:3], (version[3] if len(version) > 3 else 0)
        contract = tuple(getattr(node, "contract_version", None) or self.contract_version)
        return [(self.heartbeat.frame_id, self.encode_heartbeat(Heartbeat(0, ready=False))),
                (self.version.frame_id, self.encode_version(DutVersion(contract, software, build)))]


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


def _arbitration_key(message) -> tuple[int, int]:
    """Arbitration priority: the lower id wins; an 11-bit id beats a 29-bit one with the same leading bits."""
    if message.is_extended_id:
        return message.arbitration_id >> 18, 1
    return message.arbitration_id, 0


class SyncStepper:
    """Drives a DUT node in its own process: reads the bus until the next SYNC frame, keeping every frame it
    reads for the node (`drain()`). The rig sends SYNC last in its step, so the frames before a SYNC are that
    step's; the node gets them, SYNC included, in arbitration order (by id, then arrival) — the order in which a
    wire delivers frames queued together, as an in-process node drains them. Not reproduced: a frame that a
    wire would finish only after the DUT's phase (a long burst, e.g. the goals at t = 0) reaches an in-process
    node one step later."""

    def __init__(self, bus, convention: SyncConvention) -> None:
        self.bus = bus
        self.convention = convention
        self._sync_id = convention.sync.frame_id
        self._buffer: list = []

    def wait_for_sync(self, timeout: float) -> Sync | None:
        """The next SYNC (None if none came within `timeout` seconds); the frames before it stay buffered."""
        deadline = time.monotonic() + timeout
        while True:
            message = self.bus.recv(max(0.0, deadline - time.monotonic()))
            if message is not None:
                if message.arbitration_id == self._sync_id and not message.is_error_frame:
                    self._buffer.append(message)
                    self._buffer.sort(key=_arbitration_key)     # stable: arrival order within an id
                    return self.convention.decode_sync(bytes(message.data))
                self._buffer.append(message)
            if time.monotonic() >= deadline:   # other traffic does not keep the wait alive
                return None

    def join(self, frames: list[tuple[int, bytes]], timeout: float, period: float = ANNOUNCE_PERIOD) -> Sync | None:
        """Announce: send `frames` every `period` seconds until the first SYNC arrives (returned; None after
        `timeout` seconds), so a rig started before or after this process sees it before its SYNC 0."""
        import can

        messages = [can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, check=False)
                    for frame_id, data in frames]
        deadline = time.monotonic() + timeout
        while (remaining := deadline - time.monotonic()) > 0:
            for message in messages:
                self.bus.send(message)
            sync = self.wait_for_sync(min(period, remaining))
            if sync is not None:
                return sync
        return None

    def drain(self) -> list:
        messages, self._buffer = self._buffer, []
        return messages

    def send(self, message, timeout: float | None = None) -> None:
        self.bus.send(message, timeout)


def run_on_sync(node_factory, bus, contract: str, phase_ns: int, idle_timeout: float, join_timeout: float) -> int:
    """A DUT in its own process: build the node on a SyncStepper over `bus` (`contract`: the contract key the node
    speaks), announce it until the first SYNC (JoinTimeout after `join_timeout` seconds), then step it on every
    SYNC (at the SYNC's virtual time + phase) until no SYNC comes for `idle_timeout` seconds; the steps made."""
    convention = SyncConvention.for_robot(contract)
    stepper = SyncStepper(bus, convention)
    node = node_factory(stepper)
    sync = stepper.join(convention.announcement(node), join_timeout)
    if sync is None:
        raise JoinTimeout(f"no SYNC within {join_timeout:g} s of announcing (is the rig running on this bus?)")
    steps = 0
    while sync is not None:
        node.step(sync.time_ns + phase_ns)
        steps += 1
        sync = stepper.wait_for_sync(idle_timeout)
    return steps
