"""Operator goals as the contract's DBC defines them: a message carries goal `<name>` when its GoalName attribute
says so; its signals with a GoalParameter attribute carry the goal's parameters (a vector fills the signals that
share a name in signal order; a value-table signal takes the value's name); a signal with a GenSigStartValue is
optional (that raw value is its default, or its fixed value when it carries no parameter); E2E signals are the
sender's. Both the operator (encode) and a DUT (decode) read goals through this table."""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Mapping, Sequence, Union

from cantools.database.can import Message, Signal

from buscontract.contract import dbc_attribute, load_database

GoalValue = Union[float, Sequence[float], str]


class GoalError(ValueError):
    """Goal parameters that do not fit the goal message; names the goal and the parameter."""


@dataclass(frozen=True)
class GoalParameter:
    name: str
    signals: tuple[Signal, ...]            # one per vector element, in signal order
    default: tuple[float, ...] | None      # physical defaults, None = required

    @property
    def choices(self) -> dict[str, int]:
        table = self.signals[0].choices or {}
        return {str(label): int(raw) for raw, label in table.items()}


@dataclass(frozen=True)
class GoalMessage:
    goal: str
    message: Message
    parameters: dict[str, GoalParameter]
    fixed: dict[str, float]                # signal -> physical value sent whatever the plan says

    @property
    def cycle_ns(self) -> int:
        """The message's DBC cycle time in ns (0: sent on an event only)."""
        return int(dbc_attribute(self.message, "GenMsgCycleTime", 0) or 0) * 1_000_000

    @property
    def streamed(self) -> bool:
        """A goal whose parameters are streamed at the message's cycle (trajectory setpoints), not sent once. A
        cyclic message without parameters (the e-stop) is not a stream."""
        return bool(self.cycle_ns and self.parameters)

    def row_values(self, row: Sequence[float]) -> dict[str, GoalValue]:
        """A streamed goal's values (one setpoint row without its time) cut into its parameters, in parameter
        order: a vector parameter takes as many values as it has signals."""
        out, at = {}, 0
        for name, parameter in self.parameters.items():
            width = len(parameter.signals)
            part = list(row[at:at + width])
            out[name] = part if width > 1 else (part[0] if part else [])
            at += width
        if at != len(row):
            raise GoalError(f"goal {self.goal!r}: a setpoint row takes t and {at} value(s), got {len(row)}")
        return out

    def data_values(self, values: Mapping[str, GoalValue]) -> dict[str, float]:
        """The physical value of every data signal (E2E signals left out) for these plan parameters."""
        unknown = set(values) - set(self.parameters)
        if unknown:
            raise GoalError(f"goal {self.goal!r} has no parameter {sorted(unknown)[0]!r} "
                            f"(its parameters: {', '.join(self.parameters) or 'none'})")
        out = dict(self.fixed)
        for name, parameter in self.parameters.items():
            out.update(zip((s.name for s in parameter.signals), self._physical(parameter, values.get(name))))
        return out

    def _physical(self, parameter: GoalParameter, value: GoalValue | None) -> tuple[float, ...]:
        where = f"goal {self.goal!r}: {parameter.name}"
        if value is None:
            if parameter.default is None:
                raise GoalError(f"{where}: required (the {self.message.name} message carries it)")
            return parameter.default
        if isinstance(value, str):
            choices = parameter.choices
            if value not in choices:
                raise GoalError(f"{where}: {value!r} is not one of {', '.join(choices) or 'no named values'}")
            return (float(choices[value]),)
        vector = tuple(float(v) for v in value) if isinstance(value, (list, tuple)) else (float(value),)
        if len(vector) != len(parameter.signals):
            raise GoalError(f"{where}: takes {len(parameter.signals)} value(s), got {len(vector)}")
        for signal, number in zip(parameter.signals, vector):
            low, high = signal.minimum, signal.maximum
            if (low is not None and number < low) or (high is not None and number > high):
                raise GoalError(f"{where}: {number:g} is outside [{low:g}, {high:g}] {signal.unit or ''}".rstrip())
        return vector


def _start_value(signal: Signal) -> float | None:
    attribute = signal.dbc.attributes.get("GenSigStartValue") if signal.dbc else None
    return None if attribute is None else float(attribute.value) * signal.scale + signal.offset


def _goal_message(goal: str, message: Message) -> GoalMessage:
    grouped: dict[str, list[Signal]] = {}
    fixed: dict[str, float] = {}
    for signal in message.signals:
        if dbc_attribute(signal, "E2ERole", "None") != "None":
            continue
        name = dbc_attribute(signal, "GoalParameter", "") or ""
        if name:
            grouped.setdefault(name, []).append(signal)
        else:
            start = _start_value(signal)
            fixed[signal.name] = 0.0 if start is None else start
    parameters = {}
    for name, signals in grouped.items():
        starts = [_start_value(s) for s in signals]
        default = tuple(starts) if all(v is not None for v in starts) else None  # type: ignore[arg-type]
        parameters[name] = GoalParameter(name, tuple(signals), default)
    return GoalMessage(goal, message, parameters, fixed)


@functools.lru_cache(maxsize=None)
def goal_messages(contract: str) -> dict[str, GoalMessage]:
    """Goal name -> its message, for a contract key (buscontract.contract.dbc_path)."""
    goals = {}
    for message in load_database(contract).messages:
        goal = dbc_attribute(message, "GoalName", "") or ""
        if goal:
            goals[goal] = _goal_message(goal, message)
    return goals


def goal_message_names(contract: str) -> dict[str, str]:
    """Goal name -> the name of the DBC message carrying it."""
    return {goal: g.message.name for goal, g in goal_messages(contract).items()}
