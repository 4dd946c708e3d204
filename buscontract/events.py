"""DUT reports on the wire: a contact event is two frames (ContactEvent: counter + event time in ns;
ContactEventValue: the same counter, detector id, magnitude, direction) paired by their shared counter; an
obstacle-map entry is one frame; the sensor-frame status (what the DUT's E2E checks rejected) is one frame; a force,
contact-location or stiffness estimate is one frame each, stamped by the rig with the step that sent it. Encoders
for the DUT, an assembler for the rig."""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from buscontract.codec import CodecError, MessageCodec, codecs_for
from buscontract.contract import dbc_attribute
from buscontract.e2e import COUNTER_MODULO, FrameStatus

EVENT_TIME = "ContactEvent"
EVENT_VALUE = "ContactEventValue"
MAP_ENTRY = "ObstacleMapEntry"
FRAME_STATUS = "SensorFrameStatus"
FORCE_REPORT = "ContactForce"
LOCATION_REPORT = "ContactLocation"
STIFFNESS_REPORT = "StiffnessEstimate"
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

    @classmethod
    def tally(cls, frames: Mapping[tuple[str, str], int], missing: int) -> "FrameStatusCounts":
        """From a DUT's count of sensor frames by (message, FrameStatus value) and the frames its counters missed."""
        seen: dict[str, int] = {}
        for (_, status), count in frames.items():
            seen[status] = seen.get(status, 0) + count
        return cls(missing, seen.get(FrameStatus.FROZEN.value, 0), seen.get(FrameStatus.CORRUPTED.value, 0),
                   seen.get(FrameStatus.WRONG_LENGTH.value, 0))


@dataclass(frozen=True)
class ForceReport:
    """A ContactForce frame: the base-frame force on the robot [N] (NaN where not available), the link it acts on
    (the value table's name, None if not available), whether the component along that link's axis is left out
    (the vector is then the part normal to the axis), the DUT's reliability flag and its Jacobian's condition."""

    time_ns: int                          # the SYNC time of the step that sent it (the rig's stamp)
    force: tuple[float, float, float]
    link: str | None
    unobservable: bool
    unreliable: bool
    condition: float


@dataclass(frozen=True)
class LocationReport:
    """A ContactLocation frame: a base-frame contact point [m] (NaN where not available) on a link, what located
    it, which tracked contact it is, and whether the contact is there (valid) or has ended."""

    time_ns: int
    point: tuple[float, float, float]
    link: str | None
    source: str | None
    index: int | None
    valid: bool


@dataclass(frozen=True)
class StiffnessReport:
    """A StiffnessEstimate frame: the object's stiffness k_o and the total k_i [N/m] (NaN where not available:
    k_o then means none measurable, "rigid"), the material class, safe/dangerous and a confidence 0..1."""

    time_ns: int
    object_stiffness: float
    total_stiffness: float
    material: str | None
    dangerous: bool
    confidence: float


_REPORT_SIGNALS = {
    FORCE_REPORT: ("ForceX", "ForceY", "ForceZ", "ForceCondition", "ForceLink", "ForceUnobservable",
                   "ForceUnreliable"),
    LOCATION_REPORT: ("LocationX", "LocationY", "LocationZ", "LocationLink", "LocationSource", "LocationIndex",
                      "LocationValid"),
    STIFFNESS_REPORT: ("StiffnessObject", "StiffnessTotal", "StiffnessClass", "StiffnessDangerous",
                       "StiffnessConfidence"),
}   # what the rig reads of each estimate report (a contract whose message lacks one of them: not decoded)


class _ReportFields:
    """One report message's frame as named fields: physical values with NaN for a signal's not-available raw
    value, value-table names, 1-bit flags."""

    def __init__(self, codec: MessageCodec):
        self.codec = codec
        self._index = {name: i for i, name in enumerate(codec.signal_names)}
        self._choices = [{int(raw): str(name) for raw, name in (signal.choices or {}).items()}
                         for signal in codec.message.signals]
        self.raws: tuple = ()
        self.values: tuple = ()

    def read(self, data: bytes) -> "_ReportFields":
        self.raws, self.values = self.codec.decode_raw(data), self.codec.decode(data)
        return self

    def _missing(self, i: int) -> bool:
        missing, raw = self.codec.not_available[i], self.raws[i]
        if isinstance(missing, float):
            return math.isnan(missing) and math.isnan(raw)
        return missing is not None and raw == missing

    def value(self, name: str) -> float:
        i = self._index[name]
        return math.nan if self._missing(i) else float(self.values[i])

    def vector(self, *names: str) -> tuple[float, float, float]:
        return tuple(self.value(name) for name in names)  # type: ignore[return-value]

    def choice(self, name: str) -> str | None:
        i = self._index[name]
        return None if self._missing(i) else self._choices[i].get(int(self.raws[i]))

    def integer(self, name: str) -> int | None:
        i = self._index[name]
        return None if self._missing(i) else int(self.raws[i])

    def flag(self, name: str) -> bool:
        return bool(self.raws[self._index[name]])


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
        self._estimates = {codecs[name].frame_id: (_ReportFields(codecs[name]), read)
                           for name, read in ((FORCE_REPORT, self._force), (LOCATION_REPORT, self._location),
                                              (STIFFNESS_REPORT, self._stiffness))
                           if name in codecs and set(_REPORT_SIGNALS[name]) <= set(codecs[name].signal_names)}
        self._names = {raw: name for name, raw in detector_ids(contract).items()}
        self._times: dict[int, int] = {}
        self.unpaired = 0
        self.unreadable = 0          # report frames that do not decode (wrong length): counted, never used
        self.events: list[ContactEvent] = []
        self.map: dict[int, MapEntry] = {}
        self.frame_status: FrameStatusCounts | None = None     # the DUT's latest report, if it sent one
        #: the SYNC time of the DUT step whose frames are being fed: the estimate reports carry no time of their own,
        #: so whoever feeds the frames says which step sent them (the runner)
        self.sent_ns = 0
        self.forces: list[ForceReport] = []
        self.locations: list[LocationReport] = []
        self.stiffnesses: list[StiffnessReport] = []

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
        elif arbitration_id in self._estimates:
            fields, read = self._estimates[arbitration_id]
            read(fields.read(data))

    def _force(self, f: _ReportFields) -> None:
        self.forces.append(ForceReport(self.sent_ns, f.vector("ForceX", "ForceY", "ForceZ"), f.choice("ForceLink"),
                                       f.flag("ForceUnobservable"), f.flag("ForceUnreliable"),
                                       f.value("ForceCondition")))

    def _location(self, f: _ReportFields) -> None:
        self.locations.append(LocationReport(self.sent_ns, f.vector("LocationX", "LocationY", "LocationZ"),
                                             f.choice("LocationLink"), f.choice("LocationSource"),
                                             f.integer("LocationIndex"), f.flag("LocationValid")))

    def _stiffness(self, f: _ReportFields) -> None:
        self.stiffnesses.append(StiffnessReport(self.sent_ns, f.value("StiffnessObject"), f.value("StiffnessTotal"),
                                                f.choice("StiffnessClass"), f.flag("StiffnessDangerous"),
                                                f.value("StiffnessConfidence")))
