"""One chain of sensor elements per measured channel, built from the robot's sensor file and the plan's sensor
faults, each element seeded by its own name so adding a fault leaves every other stream alone."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, MutableSequence, Sequence

from harness import _kernel
from harness.bus.faults import seeded_random
from harness.fixture_files import read_toml
from harness.sensors.kinds import SENSOR_KINDS, Quantiser, SensorElement, SensorSpecError

SPEC_KEYS = {"unit", "range", "resolution", "noise", "nonlinearity", "full_scale", "source"}
GROUP_KEYS = {"channels", "indices"}       # a [group.<name>]: like channels, besides the SPEC_KEYS they share


@dataclass(frozen=True)
class ChannelSpec:
    name: str
    unit: str
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def source(self) -> str:
        """The plant output the channel measures: `source`, or the output of the channel's own name (two channels
        of one output are redundant sensors, each with its own noise)."""
        return self.settings.get("source", self.name)


@dataclass(frozen=True)
class SensorSpec:
    robot: str
    channels: dict[str, ChannelSpec]
    source: str


def load_sensor_spec(robot: str, path: str | Path) -> SensorSpec:
    """The sensor specification of `robot` (its description names the file): its [channel.<output>] tables, and its
    [group.<name>] tables, each standing for like channels `channels` (a name with {} for the index; `source` may
    have one too) for every index in `indices` = [first, last]."""
    path = Path(path)
    data = read_toml(path, SensorSpecError, f"sensor specification for robot {robot!r}")
    channels = {}
    for name, settings in data.get("channel", {}).items():
        channels[name] = _channel(path, f"channel.{name}", name, settings)
    for group, settings in data.get("group", {}).items():
        for name, member in _group_members(path, group, settings):
            if name in channels:
                raise SensorSpecError(f"{path}: group.{group}: {name} is also a channel of its own")
            channels[name] = _channel(path, f"group.{group}", name, member)
    return SensorSpec(robot, channels, str(path))


def _channel(path: Path, where: str, name: str, settings: Mapping[str, Any]) -> ChannelSpec:
    unknown = set(settings) - SPEC_KEYS
    if unknown:
        raise SensorSpecError(f"{path}: {where}: unknown key(s) {', '.join(sorted(unknown))}")
    if not isinstance(settings.get("source", name), str):
        raise SensorSpecError(f"{path}: {where}: source must be the name of a plant output")
    return ChannelSpec(name, settings.get("unit", "1"), dict(settings))


def _group_members(path: Path, group: str, settings: Mapping[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    where = f"{path}: group.{group}"
    template, indices = settings.get("channels"), settings.get("indices")
    if not isinstance(template, str) or template.count("{}") != 1:
        raise SensorSpecError(f"{where}: channels must be a channel name with one {{}} for the index")
    if (not isinstance(indices, list) or len(indices) != 2 or not all(type(i) is int for i in indices)
            or indices[0] > indices[1]):
        raise SensorSpecError(f"{where}: indices must be [first, last], two integers with first <= last")
    shared = {key: value for key, value in settings.items() if key not in GROUP_KEYS}
    members = []
    for index in range(indices[0], indices[1] + 1):
        member = dict(shared)
        if isinstance(member.get("source"), str):
            member["source"] = member["source"].replace("{}", str(index))
        members.append((template.replace("{}", str(index)), member))
    return members


def _spec_elements(channel: ChannelSpec, seed: int) -> list[SensorElement]:
    """The sensor itself, from its specification (its defaults are the real sensor's)."""
    settings, elements = channel.settings, []

    def make(kind: str, **params: float) -> SensorElement:
        return SENSOR_KINDS[kind](channel.name, seeded_random(seed, f"sensor:{channel.name}:{kind}"), **params)

    if "nonlinearity" in settings:
        if "full_scale" not in settings:
            raise SensorSpecError(f"channel.{channel.name}: nonlinearity needs full_scale")
        elements.append(make("nonlinearity", fraction=settings["nonlinearity"], full_scale=settings["full_scale"]))
    if settings.get("noise"):
        elements.append(make("noise", sigma=settings["noise"]))
    if "range" in settings:
        low, high = settings["range"]
        elements.append(make("range", low=low, high=high))
    if "resolution" in settings:
        elements.append(make("resolution", step=settings["resolution"]))
    return elements


@dataclass(frozen=True)
class SensorFault:
    signal: str
    kind: str
    parameters: Mapping[str, float]
    start: float = 0.0
    end: float | None = None
    name: str | None = None


class SensorChain:
    """Measured values of every channel of a sensor spec, one sample per step."""

    def __init__(self, spec: SensorSpec, faults: Sequence[SensorFault] = (), seed: int = 0):
        self.spec = spec
        self.channels = list(spec.channels)
        self.sources = [spec.channels[name].source for name in self.channels]   # the plant output of each
        self._chains: list[list] = []
        self.elements: list[list[SensorElement]] = []   # per channel, in the order a sample passes them
        by_channel: dict[str, list[SensorElement]] = {name: _spec_elements(c, seed) for name, c in spec.channels.items()}
        for fault in faults:
            element = self._fault_element(fault, seed)
            by_channel[fault.signal].append(element)
        for name in self.channels:
            elements = _with_resolution_overrides(sorted(by_channel[name], key=lambda e: e.stage))
            self.elements.append(elements)
            # elements active for the whole run are called directly, windowed ones check their window
            self._chains.append([e.transform if _always_active(e) else e.apply for e in elements])

    def _fault_element(self, fault: SensorFault, seed: int) -> SensorElement:
        if fault.signal not in self.spec.channels:
            raise SensorSpecError(f"sensor fault on {fault.signal!r}: not a measured channel "
                                  f"({', '.join(self.channels)})")
        if fault.kind not in SENSOR_KINDS:
            raise SensorSpecError(f"sensor fault on {fault.signal}: kind {fault.kind!r} is not one of "
                                  f"{', '.join(sorted(SENSOR_KINDS))}")
        name = fault.name or f"sensor-fault:{fault.signal}:{fault.kind}:{fault.start:g}"
        return SENSOR_KINDS[fault.kind](fault.signal, seeded_random(seed, name), round(fault.start * 1e9),
                                        None if fault.end is None else round(fault.end * 1e9), **fault.parameters)

    def sample(self, t_ns: int, truth: Sequence[float], out: MutableSequence[float]) -> None:
        """Measured values of all channels at t from their true values (both in channel order)."""
        for i, chain in enumerate(self._chains):
            value = truth[i]
            for element in chain:
                value = element(t_ns, value)
            out[i] = value


    def compiled_refusal(self) -> str | None:
        """Why this chain cannot run compiled (an element kind with no compiled form), or None."""
        for channel, elements in zip(self.channels, self.elements):
            for element in elements:
                if element.kind not in _kernel.SENSOR_KINDS:
                    return f"the sensor kind {element.kind!r} ({channel}) has no compiled form"
        return None

    def compiled_channels(self, sources: Sequence[int]) -> tuple:
        """Every channel as harness._kernel.PlantSide takes it: (its truth's index in the plant outputs, its
        elements' compiled forms). The streams are copied: this chain must not sample after."""
        return tuple((source, tuple(element.compiled_form() for element in elements))
                     for source, elements in zip(sources, self.elements))


def _always_active(element: SensorElement) -> bool:
    return element.start_ns == 0 and element.end_ns is None and not isinstance(element, _QuantiserWithOverrides)


class _QuantiserWithOverrides(SensorElement):
    """The channel's own quantiser, standing aside while a resolution-loss fault is active."""

    kind = Quantiser.kind
    stage = Quantiser.stage

    def __init__(self, base: Quantiser | None, overrides: list[Quantiser]):
        self.base, self.overrides = base, overrides
        self.start_ns, self.end_ns = 0, None

    def compiled_form(self) -> tuple:
        """A resolution element whose step is NaN without a quantiser of its own, with the overrides' windows."""
        step = self.base.params["step"] if self.base is not None else math.nan
        windows = tuple((q.start_ns, -1 if q.end_ns is None else q.end_ns, q.params["step"]) for q in self.overrides)
        state = (self.base or self.overrides[0]).rng.getstate()
        return (self.kind, (step,), 0, -1, state, windows)

    def apply(self, t_ns: int, value: float) -> float:
        for override in self.overrides:
            if override.active(t_ns):
                return override.transform(t_ns, value)
        return self.base.transform(t_ns, value) if self.base is not None else value


def _with_resolution_overrides(elements: list[SensorElement]) -> list[SensorElement]:
    quantisers = [e for e in elements if isinstance(e, Quantiser)]
    if len(quantisers) <= 1 and not any(q.start_ns or q.end_ns for q in quantisers):
        return elements
    base = next((q for q in quantisers if q.start_ns == 0 and q.end_ns is None), None)
    overrides = [q for q in quantisers if q is not base]
    merged = _QuantiserWithOverrides(base, overrides)
    position = elements.index(quantisers[0])
    rest = [e for e in elements if not isinstance(e, Quantiser)]
    rest.insert(position, merged)
    return rest
