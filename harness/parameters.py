"""The numeric parameters of a registered kind (sensor-fault and bus-fault kinds): known names, required ones,
finite values, ranges and whole numbers, checked by the kind's own class; a failure names the parameter."""
from __future__ import annotations

import math
from typing import Mapping

_NO_VALUE = object()


class ParameterError(ValueError):
    """One parameter of a kind is unknown, missing or out of its range: `parameter` names it, `detail` says why
    (with the value when there is one)."""

    def __init__(self, parameter: str, reason: str, value: object = _NO_VALUE):
        self.parameter = parameter
        self.detail = reason if value is _NO_VALUE else f"{value!r} {reason}"
        super().__init__(f"{parameter} = {self.detail}" if value is not _NO_VALUE else f"{parameter}: {reason}")


def check_names(kind: str, allowed: Mapping[str, float | None], given: Mapping[str, object]) -> None:
    """Every given name is a parameter of `kind` and a finite number (a bool or a string is not a number); every
    required one (default None) is given."""
    names = ", ".join(sorted(allowed)) or "none"
    for name, value in given.items():
        if name not in allowed:
            raise ParameterError(name, f"unknown parameter for kind {kind!r} (allowed: {names})")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(name, "is not a number", value)
        if not math.isfinite(value):
            raise ParameterError(name, "is not a finite number", value)
    for name, default in allowed.items():
        if default is None and name not in given:
            raise ParameterError(name, f"kind {kind!r} needs it (a required parameter)")


def in_range(params: Mapping[str, float], name: str, low: float = -math.inf, high: float = math.inf) -> float:
    """`params[name]` within [low, high]."""
    value = params[name]
    if not low <= value <= high:
        raise ParameterError(name, f"must lie in [{low:g}, {high:g}]", value)
    return value


def probability(params: Mapping[str, float], name: str) -> float:
    return in_range(params, name, 0.0, 1.0)


def positive(params: Mapping[str, float], name: str, high: float = math.inf) -> float:
    value = params[name]
    if not value > 0.0:
        raise ParameterError(name, "must be positive", value)
    if value > high:
        raise ParameterError(name, f"must be at most {high:g}", value)
    return value


def not_negative(params: Mapping[str, float], name: str, high: float = math.inf) -> float:
    value = params[name]
    if not value >= 0.0:
        raise ParameterError(name, "must not be negative", value)
    if value > high:
        raise ParameterError(name, f"must be at most {high:g}", value)
    return value


def whole(params: Mapping[str, float], name: str, low: int, high: int) -> int:
    """A whole number in [low, high]."""
    value = params[name]
    if not (math.isfinite(value) and value == int(value) and low <= value <= high):
        raise ParameterError(name, f"must be a whole number in [{low}, {high}]", value)
    return int(value)
