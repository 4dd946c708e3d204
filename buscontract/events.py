"""DUT reports on the wire: a contact event is two frames (ContactEvent: counter + event time in ns;
ContactEventValue: the same counter, detector id, magnitude, direction) paired by their shared counter; an
obstacle-map entry is one frame; the sensor-frame status (what the DUT's E2E checks rejected) is one frame. Encoders
for the DUT, an assembler for the rig."""
from __future__ import annotations

import math
from dataclasses import dataclass

from buscontract.codec import CodecError, MessageCodec, codecs_for
from buscontract.contract import dbc_attribute
from buscontract.e2e import COUNTER_MODULO

EVENT_TIME = "ContactEvent"
EVENT_VALUE = "ContactEventValue"
MAP_ENTRY = "ObstacleMapEntry"
FRAME_STATUS = "SensorFrameStatus"
FRAME_COUNT_LIMIT = 65534            # the status counts saturate here (0xFFFF is the not-available value)


def detector_ids(contract: str) -> dict[str, int]:
    """Detector name -> wire id, from the DBC's value table (the DESIGN.md detector ids)."""
    signal = codecs_for(contract)[EVENT_VALUE].message.get_signal_by_name("Detector")
    return {str(name): int(raw) for raw, name in signal.choices.items()}


@dataclass(frozen=True)
class DetectorTraits:
    """What a contract says its detectors' events carry (ContactEventValue's attributes, space-separated ids):
    a force estimate as magnitude [N], a direction, a direction blind along the section's n_c (MODELS.md §2)."""

    force: frozenset[str] = frozenset()
    direction: frozenset[str] = frozenset()
    projected: frozenset[str] = frozenset()


def detector_traits(contract: str) -> DetectorTraits:
    message = codecs_for(contract)[EVENT_VALUE].message

    def ids(attribute: str) -> frozenset[str]:
        return frozenset(str(dbc_attribute(message, attribute, "") or "").split())

    return DetectorTraits(ids("ForceDetectors"), ids("DirectionDetectors"), ids("ProjectedDirectionDetectors"))


@dataclass(frozen=True)
class ContactEvent:
    detector: str
    time_ns: int
    magnitude: float
    direction: tuple[float, float, float]


@dataclass(frozen=True)
class MapEntry:
    index: int
    position: tuple[float, float, float]
    valid: bool


@dataclass(frozen=True)
class FrameStatusCounts:
    """Sensor frames the DUT rejected since it started: missing (counter gaps), frozen, corrupted, wrong length."""

    missing: int = 0
    frozen: int = 0
    corrupted: int = 0
    wrong_length: int = 0


class EventEncoder:
    """The DUT side: frames (id, payload) for contact events and obstacle-map entries."""

    def __init__(self, contract: str):
        codecs = codecs_for(contract, strict=False)
        self._time: MessageCodec = codecs[EVENT_TIME]
        self._value: MessageCodec = codecs[EVENT_VALUE]
        self._map: MessageCodec | None = codecs.get(MAP_ENTRY)          # not every contract has these
        self._status: MessageCodec | None = codecs.get(FRAME_STATUS)
        self._ids = detector_ids(contract)
        self._counter = 0

    def event(self, event: ContactEvent) -> list[tuple[int, bytes]]:
        if event.detector not in self._ids:
            raise ValueError(f"unknown detector {event.detector!r}; the contract has {', '.join(self._ids)}")
        counter = self._counter
        self._counter = (counter + 1) % COUNTER_MODULO
        direction = _unit(event.direction)
        time_frame = self._time.encode_raw((counter, int(event.time_ns)))
        value_frame = self._value.encode((counter, self._ids[event.detector], float(event.magnitude), *direction))
        return [(self._time.frame_id, time_frame), (self._value.frame_id, value_frame)]

    def map_entry(self, entry: MapEntry) -> tuple[int, bytes]:
        if self._map is None:
            raise ValueError(f"the contract has no {MAP_ENTRY} message")
        return self._map.frame_id, self._map.encode((entry.index, *entry.position, int(entry.valid)))

    def frame_status(self, counts: FrameStatusCounts) -> tuple[int, bytes]:
        if self._status is None:
            raise ValueError(f"the contract has no {FRAME_STATUS} message")
        raws = (counts.missing, counts.frozen, counts.corrupted, counts.wrong_length)
        return self._status.frame_id, self._status.encode_raw(tuple(min(r, FRAME_COUNT_LIMIT) for r in raws))


def _unit(direction: tuple[float, float, float]) -> tuple[float, float, float]:
    norm = math.sqrt(sum(c * c for c in direction))
    return tuple(c / norm for c in direction) if norm > 0 else (0.0, 0.0, 0.0)  # type: ignore[return-value]


class EventAssembler:
    """The rig side: feed every received frame; complete contact events and map entries come out."""

    def __init__(self, contract: str):
        codecs = codecs_for(contract)
        self._time, self._value = codecs[EVENT_TIME], codecs[EVENT_VALUE]
        self._map, self._status = codecs.get(MAP_ENTRY), codecs.get(FRAME_STATUS)   # optional reports
        self._map_id = self._map.frame_id if self._map is not None else None
        self._status_id = self._status.frame_id if self._status is not None else None
        self._names = {raw: name for name, raw in detector_ids(contract).items()}
        self._times: dict[int, int] = {}
        self.unpaired = 0
        self.unreadable = 0          # report frames that do not decode (wrong length): counted, never used
        self.events: list[ContactEvent] = []
        self.map: dict[int, MapEntry] = {}
        self.frame_status: FrameStatusCounts | None = None     # the DUT's latest report, if it sent one

    def feed(self, arbitration_id: int, data: bytes) -> None:
        try:
            self._feed(arbitration_id, data)
        except CodecError:
            self.unreadable += 1

    def _feed(self, arbitration_id: int, data: bytes) -> None:
        if arbitration_id == self._time.frame_id:
            counter, time_ns = self._time.decode_raw(data)
            if int(counter) in self._times:
                self.unpaired += 1
            self._times[int(counter)] = int(time_ns)
        elif arbitration_id == self._value.frame_id:
            counter, detector, magnitude, dx, dy, dz = self._value.decode(data)
            time_ns = self._times.pop(int(counter), None)
            if time_ns is None:
                self.unpaired += 1
                return
            name = self._names.get(int(detector), f"detector_{int(detector)}")
            self.events.append(ContactEvent(name, time_ns, float(magnitude), (dx, dy, dz)))
        elif arbitration_id == self._map_id:
            index, x, y, z, valid = self._map.decode(data)
            entry = MapEntry(int(index), (x, y, z), bool(valid))
            if entry.valid:
                self.map[entry.index] = entry
            else:
                self.map.pop(entry.index, None)
        elif arbitration_id == self._status_id:
            self.frame_status = FrameStatusCounts(*(int(raw) for raw in self._status.decode_raw(data)))
