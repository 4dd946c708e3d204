"""The mapping FMU variable <-> DBC signal that drives the plant-side nodes (`fixtures/mappings/<robot>.toml`),
checked against the robot's bus contract: a new robot needs a DBC and a mapping, not a new class."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from buscontract.codec import codecs_for
from buscontract.e2e import e2e_layout
from harness.fixture_files import read_toml



class MappingError(ValueError):
    """A mapping file that does not fit the bus contract; the message names the file, the key and why."""


@dataclass(frozen=True)
class MessageMapping:
    message: str
    signals: dict[str, str]                    # DBC signal -> FMU variable, in the codec's data-signal order
    when: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class SignalMapping:
    robot: str
    contract: str                              # the bus contract the messages belong to (buscontract key)
    sensors: tuple[MessageMapping, ...]
    actuators: tuple[MessageMapping, ...]
    timeout_cycles: int
    hold: dict[str, str]                       # plant input -> plant output it is held at in the safe state
    source: str
    set_to: dict[str, float] = field(default_factory=dict)   # plant input -> constant in the safe state (a brake)

    def actuators_for(self, parameters: dict[str, float]) -> tuple[MessageMapping, ...]:
        """The command messages active for the plant's parameters (e.g. its actuation mode)."""
        return tuple(m for m in self.actuators if all(parameters.get(k) == v for k, v in m.when.items()))

    def variables(self) -> set[str]:
        names = {v for m in (*self.sensors, *self.actuators) for v in m.signals.values()}
        return names | set(self.hold) | set(self.hold.values()) | set(self.set_to)


def load_mapping(robot: str, path: str | Path, contract: str) -> SignalMapping:
    """The mapping file of `robot` (its description names it), checked against the `contract`'s messages."""
    path = Path(path)
    data = read_toml(path, MappingError, f"signal mapping for robot {robot!r}")
    return parse_mapping(data, robot, str(path), contract)


def parse_mapping(data: dict, robot: str, source: str, contract: str) -> SignalMapping:
    unknown = set(data) - {"robot", "sensor", "actuator", "safe_state"}
    if unknown:
        raise MappingError(f"{source}: unknown key(s) {', '.join(sorted(unknown))}")
    if data.get("robot") != robot:
        raise MappingError(f"{source}: robot = {data.get('robot')!r}, expected {robot!r}")
    codecs = codecs_for(contract)
    sensors = tuple(_message(entry, f"sensor[{i}]", codecs, source) for i, entry in enumerate(data.get("sensor", [])))
    actuators = tuple(_message(entry, f"actuator[{i}]", codecs, source)
                      for i, entry in enumerate(data.get("actuator", [])))
    safe = data.get("safe_state", {})
    extra = set(safe) - {"timeout_cycles", "hold", "set"}
    if extra:
        raise MappingError(f"{source}: safe_state: unknown key(s) {', '.join(sorted(extra))}")
    timeout = safe.get("timeout_cycles", 3)
    if not isinstance(timeout, int) or timeout < 1:
        raise MappingError(f"{source}: safe_state.timeout_cycles = {timeout!r} must be a whole number ≥ 1")
    commanded = {v for m in actuators for v in m.signals.values()}
    hold = _safe_inputs(safe.get("hold", {}), "hold", commanded, source)
    set_to = _safe_inputs(safe.get("set", {}), "set", commanded, source)
    for name in hold:
        if name in set_to:
            raise MappingError(f"{source}: safe_state.set.{name}: also in safe_state.hold (give one)")
        if not isinstance(hold[name], str):
            raise MappingError(f"{source}: safe_state.hold.{name} = {hold[name]!r} must name a plant output")
    for name, value in set_to.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise MappingError(f"{source}: safe_state.set.{name} = {value!r} must be a finite number")
    return SignalMapping(robot, contract, sensors, actuators, timeout, hold, source,
                         {name: float(value) for name, value in set_to.items()})


def _safe_inputs(table: object, key: str, commanded: set[str], source: str) -> dict:
    """`safe_state.hold` or `.set`: a table keyed by plant inputs that some actuator message sets."""
    if not isinstance(table, dict):
        raise MappingError(f"{source}: safe_state.{key} must be a table of plant inputs")
    for name in table:
        if name not in commanded:
            raise MappingError(f"{source}: safe_state.{key}.{name}: not a plant input any actuator message sets")
    return dict(table)


def _message(entry: dict, key: str, codecs, source: str) -> MessageMapping:
    extra = set(entry) - {"message", "signals", "when"}
    if extra:
        raise MappingError(f"{source}: {key}: unknown key(s) {', '.join(sorted(extra))}")
    name = entry.get("message")
    if name not in codecs:
        raise MappingError(f"{source}: {key}.message = {name!r} is not a message of the {source.split('/')[-1]} "
                           f"contract")
    codec = codecs[name]
    layout = e2e_layout(codec.message)
    managed = {codec.signal_names[i] for i in (layout.counter_index, layout.crc_index) if i is not None}
    data_signals = [s for s in codec.signal_names if s not in managed]
    signals = dict(entry.get("signals", {}))
    for signal in signals:
        if signal not in data_signals:
            raise MappingError(f"{source}: {key}.signals.{signal}: message {name} has no data signal {signal!r} "
                               f"(data signals: {', '.join(data_signals)})")
    missing = [s for s in data_signals if s not in signals]
    if missing:
        raise MappingError(f"{source}: {key}.signals: message {name} needs a variable for {', '.join(missing)}")
    when = {k: float(v) for k, v in entry.get("when", {}).items()}
    return MessageMapping(name, {s: signals[s] for s in data_signals}, when)
