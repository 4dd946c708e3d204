"""Bus faults declared as data (`message = …` or `node = …`, kind, parameters, start, end), one registered class per
kind, each seeded by its own name, checking its own parameters and targets (`check_parameters`, `targets`, also
at plan load) and counting what it did. Sender-side kinds act before arbitration (drop, delay,
reorder, corrupt, frozen, silence); `bit_errors` acts on the wire and drives fault confinement; `babbling` adds a
flooding node."""
from __future__ import annotations

import random
import zlib
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Mapping

import can
import numpy as np

from harness.bus.vtime import NS_PER_S
from harness.parameters import ParameterError, check_names, not_negative, probability, whole
from harness.registry import registrar

BUS_FAULT_KINDS: dict[str, type["BusFault"]] = {}
MAX_DELAY_S = 3600.0                  # the longest a delay fault holds a frame back (the longest run)


class BusFaultError(ValueError):
    """A fault specification the rig cannot build (unknown kind, message or node, bad parameter)."""


register_bus_fault = registrar(BUS_FAULT_KINDS)


def seeded_random(seed: int, name: str) -> random.Random:
    """A random stream of its own for `name`: SeedSequence(seed, spawn_key=(crc32(name),)) (DESIGN.md §4)."""
    sequence = np.random.SeedSequence(seed, spawn_key=(zlib.crc32(name.encode()),))
    return random.Random(int.from_bytes(sequence.generate_state(4, dtype=np.uint32).tobytes(), "little"))


@dataclass(frozen=True)
class Target:
    """What a fault acts on: the frames of some ids, or everything a node sends."""

    ids: frozenset[int] | None = None
    node: str | None = None

    def matches(self, node: str, message: can.Message) -> bool:
        if self.node is not None and node != self.node:
            return False
        return self.ids is None or message.arbitration_id in self.ids


class BusFault:
    """Common machinery: target, active window [start, end), own random stream, counters."""

    kind: ClassVar[str] = ""
    parameters: ClassVar[dict[str, float]] = {}   # name -> default
    targets: ClassVar[tuple[str, ...]] = ("message", "node")   # what a fault of this kind may name
    adds_node: ClassVar[bool] = False             # its node is a new one on the bus, not one of the rig's

    def __init__(self, name: str, target: Target, start_ns: int, end_ns: int | None, rng: random.Random,
                 **params: float):
        unknown = set(params) - set(self.parameters)
        if unknown:
            raise BusFaultError(f"bus fault {name}: unknown parameter(s) {', '.join(sorted(unknown))} for kind "
                                f"{self.kind!r} (allowed: {', '.join(sorted(self.parameters)) or 'none'})")
        self.name = name
        self.target = target
        self.start_ns = start_ns
        self.end_ns = end_ns
        self.rng = rng
        try:
            self.params = self.check_parameters(params)
        except ParameterError as error:
            raise BusFaultError(f"bus fault {name}: {error}") from None
        self.counts: dict[str, int] = {"matched": 0}
        self.setup()

    @classmethod
    def check_parameters(cls, given: Mapping[str, float]) -> dict[str, float]:
        """The kind's parameters, defaults filled in, if every one is known, finite and in its range; else a
        ParameterError naming it (the plan loader reports it under the fault's key)."""
        check_names(cls.kind, cls.parameters, given)
        params = {**cls.parameters, **given}
        cls.check(params)
        return params

    @classmethod
    def check(cls, params: Mapping[str, float]) -> None:
        """The ranges of the kind's parameters (they are known and finite here)."""

    def setup(self) -> None:
        """The fault's state and checks of its target, once its parameters are checked."""

    def active(self, now_ns: int) -> bool:
        return now_ns >= self.start_ns and (self.end_ns is None or now_ns < self.end_ns)

    def _count(self, key: str, n: int = 1) -> None:
        self.counts[key] = self.counts.get(key, 0) + n


class SenderFault(BusFault):
    """Acts on a frame as its node hands it to the controller."""

    def on_send(self, node: str, message: can.Message, now_ns: int) -> list[tuple[can.Message, int]]:
        if not self.active(now_ns) or not self.target.matches(node, message):
            return [(message, 0)]
        self._count("matched")
        return self.act(message, now_ns)

    def act(self, message: can.Message, now_ns: int) -> list[tuple[can.Message, int]]:
        raise NotImplementedError


def _copy_with_data(message: can.Message, data: bytes | bytearray) -> can.Message:
    return can.Message(timestamp=message.timestamp, arbitration_id=message.arbitration_id,
                       is_extended_id=message.is_extended_id, is_fd=message.is_fd,
                       bitrate_switch=message.bitrate_switch, dlc=message.dlc, data=bytes(data),
                       channel=message.channel, check=False)


@register_bus_fault("drop")
class Drop(SenderFault):
    """Each matching frame is lost with `probability`; a loss then takes `burst` consecutive frames (burst ≥ 1)."""

    parameters = {"probability": 1.0, "burst": 1.0}

    @classmethod
    def check(cls, params):
        probability(params, "probability")
        whole(params, "burst", 1, 2**31)

    def setup(self) -> None:
        self._remaining = 0

    def act(self, message, now_ns):
        if self._remaining == 0 and self.rng.random() < self.params["probability"]:
            self._remaining = int(self.params["burst"])
        if self._remaining:
            self._remaining -= 1
            self._count("dropped")
            return []
        return [(message, 0)]


@register_bus_fault("delay")
class Delay(SenderFault):
    """Each matching frame reaches arbitration `delay` + U(0, `jitter`) seconds late."""

    parameters = {"delay": 0.0, "jitter": 0.0}

    @classmethod
    def check(cls, params):
        for key in ("delay", "jitter"):
            not_negative(params, key, MAX_DELAY_S)

    def act(self, message, now_ns):
        extra = self.params["delay"] + self.params["jitter"] * self.rng.random()
        self._count("delayed")
        return [(message, round(extra * NS_PER_S))]


@register_bus_fault("reorder")
class Reorder(SenderFault):
    """With `probability`, a matching frame is held back and sent after the next matching frame."""

    parameters = {"probability": 1.0}

    @classmethod
    def check(cls, params):
        probability(params, "probability")

    def setup(self) -> None:
        self._held: can.Message | None = None

    def act(self, message, now_ns):
        if self._held is not None:
            held, self._held = self._held, None
            self._count("reordered")
            return [(message, 0), (held, 0)]
        if self.rng.random() < self.params["probability"]:
            self._held = message
            return []
        return [(message, 0)]


@register_bus_fault("corrupt")
class Corrupt(SenderFault):
    """With `probability`, `bits` random payload bits flip before the CRC is computed, so the frame passes the
    CAN CRC and only the contract's checksum and counter can catch it."""

    parameters = {"probability": 1.0, "bits": 1.0}

    @classmethod
    def check(cls, params):
        probability(params, "probability")
        whole(params, "bits", 1, 8 * 64)          # at most every bit of the longest (CAN FD) payload

    def act(self, message, now_ns):
        if not message.data or self.rng.random() >= self.params["probability"]:
            return [(message, 0)]
        data = bytearray(message.data)
        for position in self.rng.sample(range(8 * len(data)), min(int(self.params["bits"]), 8 * len(data))):
            data[position // 8] ^= 1 << (position % 8)
        self._count("corrupted")
        return [(_copy_with_data(message, data), 0)]


@register_bus_fault("frozen")
class Frozen(SenderFault):
    """From the window's start every matching frame carries the payload of the first one of its id and format
    (frozen counter); a classic and an FD frame of one id keep a payload each, so no frame gets a length its format
    cannot carry."""

    parameters: ClassVar[dict[str, float]] = {}

    def setup(self) -> None:
        self._payloads: dict[tuple[int, bool, bool], bytes] = {}

    def act(self, message, now_ns):
        key = (message.arbitration_id, message.is_extended_id, message.is_fd)
        frozen = self._payloads.setdefault(key, bytes(message.data))
        self._count("frozen")
        return [(_copy_with_data(message, frozen), 0)]


@register_bus_fault("silence")
class Silence(SenderFault):
    """Matching frames are never sent while the window is open (a silent node or a dead message)."""

    parameters: ClassVar[dict[str, float]] = {}

    def act(self, message, now_ns):
        self._count("silenced")
        return []


@register_bus_fault("bit_errors")
class BitErrors(BusFault):
    """Wire bit errors on matching frames: each bit is hit with probability `rate` (1 = every frame, a burst);
    the first hit bit aborts the frame with an error frame and a retransmission."""

    parameters = {"rate": 1.0}

    @classmethod
    def check(cls, params):
        probability(params, "rate")

    def bit_error_position(self, node: str, message: can.Message, bits: int, now_ns: int) -> int | None:
        if not self.active(now_ns) or not self.target.matches(node, message):
            return None
        self._count("matched")
        rate = self.params["rate"]
        frame_error_probability = 1.0 if rate >= 1.0 else 1.0 - (1.0 - rate) ** bits
        if self.rng.random() >= frame_error_probability:
            return None
        self._count("errors")
        # the bit that failed, uniform over the frame up to its end of frame (at least SOF)
        return 1 + int(self.rng.random() * (bits - 4))


@register_bus_fault("babbling")
class Babbling(BusFault):
    """A node that floods frame `id` (default 0x001, high priority; an 11-bit id, or 29-bit with `extended` = 1)
    with `length` data bytes (a classic frame: 0-8) back to back while the window is open."""

    parameters = {"id": 1.0, "length": 8.0, "extended": 0.0}
    targets = ("node",)
    adds_node = True

    @classmethod
    def check(cls, params):
        extended = whole(params, "extended", 0, 1)
        whole(params, "id", 0, 0x1FFFFFFF if extended else 0x7FF)
        whole(params, "length", 0, 8)

    def setup(self) -> None:
        if self.target.node is None:
            raise BusFaultError(f"bus fault {self.name}: babbling needs node = \"<name of the babbling node>\"")
        self.node = self.target.node
        self._message = can.Message(arbitration_id=int(self.params["id"]), is_extended_id=bool(self.params["extended"]),
                                    data=bytes(int(self.params["length"])), check=False)

    def next_time(self, t_ns: int) -> int | None:
        if self.end_ns is not None and t_ns >= self.end_ns:
            return None
        return max(t_ns, self.start_ns)

    def frame(self) -> can.Message:
        self._count("frames")
        return self._message


@dataclass
class BuiltFaults:
    send: list[SenderFault]
    wire: list[BitErrors]
    floods: list[Babbling]

    @property
    def all(self) -> list[BusFault]:
        return [*self.send, *self.wire, *self.floods]


def build_bus_faults(specs: list[Mapping[str, Any]], message_ids: Mapping[str, int], nodes: set[str] | None,
                     seed: int) -> BuiltFaults:
    """Build faults from specs (kind, message | node, start, end [s], parameters, optional name), resolving DBC
    message names through `message_ids`; errors name the fault and the offending key."""
    built = BuiltFaults([], [], [])
    for index, spec in enumerate(specs):
        fault = _build_one(dict(spec), index, message_ids, nodes, seed)
        if isinstance(fault, BitErrors):
            built.wire.append(fault)
        elif isinstance(fault, Babbling):
            built.floods.append(fault)
        else:
            built.send.append(fault)
    return built


def _build_one(spec: dict[str, Any], index: int, message_ids: Mapping[str, int], nodes: set[str] | None,
               seed: int) -> BusFault:
    kind = spec.pop("kind", None)
    label = f"bus fault #{index + 1}"
    if kind not in BUS_FAULT_KINDS:
        raise BusFaultError(f"{label}: kind {kind!r} is not one of {', '.join(sorted(BUS_FAULT_KINDS))}")
    message, node = spec.pop("message", None), spec.pop("node", None)
    if (message is None) == (node is None) and kind != "babbling":
        raise BusFaultError(f"{label} ({kind}): give exactly one of message or node")
    if message is not None and message not in message_ids:
        raise BusFaultError(f"{label} ({kind}): message {message!r} is not in the bus contract")
    if node is not None and nodes is not None and node not in nodes and kind != "babbling":
        raise BusFaultError(f"{label} ({kind}): node {node!r} is not on this bus ({', '.join(sorted(nodes))})")
    start, end = float(spec.pop("start", 0.0)), spec.pop("end", None)
    if end is not None and float(end) <= start:
        raise BusFaultError(f"{label} ({kind}): end {end} must come after start {start}")
    name = str(spec.pop("name", f"{kind}:{message or node}:{start:g}"))
    target = Target(ids=frozenset({message_ids[message]}) if message else None, node=node)
    params = {key: float(value) for key, value in spec.items()}
    return BUS_FAULT_KINDS[kind](name, target, round(start * NS_PER_S),
                                 None if end is None else round(float(end) * NS_PER_S), seeded_random(seed, name),
                                 **params)


HUB_FAULT_KINDS = ("drop", "reorder", "corrupt", "frozen", "silence")


def as_frame_filter(faults: list[SenderFault], clock_ns: Callable[[], int]) -> Callable[[can.Message], list]:
    """Sender-side faults as a hub frame filter: the sender is the frame's channel (the hub's client name) and the
    fault windows run on `clock_ns` (the hub is a wall-clock device; timing faults need the lockstep bus)."""
    for fault in faults:
        if fault.kind not in HUB_FAULT_KINDS:
            raise BusFaultError(f"bus fault {fault.name}: kind {fault.kind!r} cannot act in the hub "
                                f"(it can: {', '.join(HUB_FAULT_KINDS)})")

    def frame_filter(message: can.Message) -> list[can.Message]:
        frames = [message]
        now = clock_ns()
        for fault in faults:
            frames = [out for frame in frames for out, _ in fault.on_send(str(frame.channel), frame, now)]
        return frames

    return frame_filter
