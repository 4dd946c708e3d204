"""Measurements in the OpenHTF manner: every number a run is judged by has a name, a unit, a limit and a margin,
and lands in the result; the verdict follows from them. JSON, JUnit and HTML are sinks on the same record."""
from __future__ import annotations

import math
import operator
from dataclasses import asdict, dataclass

OPERATORS = {"<": operator.lt, "<=": operator.le, "==": operator.eq, ">=": operator.ge, ">": operator.gt}


@dataclass(frozen=True)
class Measurement:
    name: str
    value: float | None
    unit: str
    op: str | None = None
    limit: float | None = None
    passed: bool | None = None       # None: reported, not judged
    id: str | None = None

    @property
    def judged(self) -> bool:
        return self.op is not None

    @property
    def margin(self) -> float | None:
        """How far inside (+) or outside (−) its limit the value lies, in the metric's unit."""
        if not self.judged or self.value is None or math.isnan(self.value):
            return None
        if self.op in ("<", "<="):
            return self.limit - self.value
        if self.op in (">", ">="):
            return self.value - self.limit
        return 0.0 - abs(self.value - self.limit) if self.value != self.limit else 0.0

    def describe(self) -> str:
        """`lvn_raw.recall = 0 (required >= 1) [REQ-RIG-01]`, `dim.false_alarm_rate [1/s] = 0.5 (required < 0.1)`:
        the unit in brackets after the name, as on a plot's axis, and none for a dimensionless one ("1"), so a
        unit cannot be read as a value."""
        unit = "" if self.unit in ("", "1") else f" [{self.unit}]"
        value = "not computed" if self.value is None or math.isnan(self.value) else f"{self.value:.6g}"
        requirement = f" [{self.id}]" if self.id else ""
        return f"{self.name}{unit} = {value} (required {self.op} {self.limit:g}){requirement}"

    def as_dict(self) -> dict:
        out = asdict(self)
        if self.value is not None and math.isnan(self.value):
            out["value"] = None
        out["margin"] = self.margin
        return out


def judge(name: str, value: float | None, unit: str, op: str, limit: float, requirement: str | None) -> Measurement:
    """A judged measurement; a value that could not be computed (None, NaN) fails."""
    computable = value is not None and not math.isnan(value)
    passed = bool(computable and OPERATORS[op](value, limit))
    return Measurement(name, value, unit, op, limit, passed, requirement)
