"""Sensor-chain elements, one registered class per kind; each transforms one sample and has its own seeded
random stream. `stage` orders a channel's elements the way a physical sensor does: errors of the quantity first,
then the transducer (non-linearity, noise, saturation, quantiser), then the digital faults (stuck, delay, dropout)."""
from __future__ import annotations

import math
import random
from collections import deque
from typing import ClassVar

from harness.registry import registrar

SENSOR_KINDS: dict[str, type["SensorElement"]] = {}
S_PER_NS = 1e-9


class SensorSpecError(ValueError):
    """A sensor element the chain cannot build (unknown kind, bad or missing parameter); names channel and key."""


register_sensor_kind = registrar(SENSOR_KINDS)


class SensorElement:
    kind: ClassVar[str] = ""
    stage: ClassVar[int] = 0
    parameters: ClassVar[dict[str, float | None]] = {}   # name -> default (None = required)

    def __init__(self, channel: str, rng: random.Random, start_ns: int = 0, end_ns: int | None = None,
                 **params: float):
        unknown = set(params) - set(self.parameters)
        if unknown:
            raise SensorSpecError(f"{channel}: {self.kind}: unknown parameter(s) {', '.join(sorted(unknown))} "
                                  f"(allowed: {', '.join(sorted(self.parameters)) or 'none'})")
        missing = [k for k, default in self.parameters.items() if default is None and k not in params]
        if missing:
            raise SensorSpecError(f"{channel}: {self.kind}: needs {', '.join(missing)}")
        self.channel = channel
        self.rng = rng
        self.start_ns, self.end_ns = start_ns, end_ns
        self.params = {**{k: v for k, v in self.parameters.items() if v is not None}, **params}
        self.validate()

    def validate(self) -> None:
        """Check the parameters; raise SensorSpecError naming channel and key."""

    def _positive(self, key: str) -> None:
        if not self.params[key] > 0:
            raise SensorSpecError(f"{self.channel}: {self.kind}: {key} = {self.params[key]} must be positive")

    def active(self, t_ns: int) -> bool:
        return t_ns >= self.start_ns and (self.end_ns is None or t_ns < self.end_ns)

    def apply(self, t_ns: int, value: float) -> float:
        return self.transform(t_ns, value) if self.active(t_ns) else value

    def transform(self, t_ns: int, value: float) -> float:
        raise NotImplementedError


@register_sensor_kind("offset")
class Offset(SensorElement):
    stage = 10
    parameters = {"value": None}

    def transform(self, t_ns, value):
        return value + self.params["value"]


@register_sensor_kind("drift")
class Drift(SensorElement):
    """A ramp of `rate` per second from the start, plus a random walk of `random_walk` per √s (per-sample steps)."""

    stage = 11
    parameters = {"rate": 0.0, "random_walk": 0.0}

    def validate(self):
        if self.params["random_walk"] < 0:
            raise SensorSpecError(f"{self.channel}: drift: random_walk must not be negative")
        self._walk = 0.0
        self._last_ns: int | None = None

    def transform(self, t_ns, value):
        if self.params["random_walk"] and self._last_ns is not None:
            self._walk += self.rng.gauss(0.0, self.params["random_walk"] * math.sqrt((t_ns - self._last_ns) * S_PER_NS))
        self._last_ns = t_ns
        return value + self.params["rate"] * (t_ns - self.start_ns) * S_PER_NS + self._walk


@register_sensor_kind("nonlinearity")
class Nonlinearity(SensorElement):
    """e = a FS (3√3/2) x (x² − 1), x = value/FS: a peak of a·FS at |x| = 1/√3 (MODELS.md §4c)."""

    stage = 20
    parameters = {"fraction": None, "full_scale": None}

    def validate(self):
        self._positive("full_scale")

    def transform(self, t_ns, value):
        full_scale = self.params["full_scale"]
        x = value / full_scale
        return value + self.params["fraction"] * full_scale * (3 * math.sqrt(3) / 2) * x * (x * x - 1)


@register_sensor_kind("noise")
class WhiteNoise(SensorElement):
    stage = 30
    parameters = {"sigma": None}

    def validate(self):
        if self.params["sigma"] < 0:
            raise SensorSpecError(f"{self.channel}: noise: sigma must not be negative")

    def transform(self, t_ns, value):
        return value + self.rng.gauss(0.0, self.params["sigma"])


@register_sensor_kind("spikes")
class Spikes(SensorElement):
    """With `probability` per sample, add ±`amplitude` (sign at random)."""

    stage = 35
    parameters = {"probability": None, "amplitude": None}

    def validate(self):
        if not 0 <= self.params["probability"] <= 1:
            raise SensorSpecError(f"{self.channel}: spikes: probability must lie in [0, 1]")

    def transform(self, t_ns, value):
        if self.rng.random() < self.params["probability"]:
            return value + (self.params["amplitude"] if self.rng.random() < 0.5 else -self.params["amplitude"])
        return value


@register_sensor_kind("range")
class Saturation(SensorElement):
    stage = 40
    parameters = {"low": None, "high": None}

    def validate(self):
        if not self.params["low"] < self.params["high"]:
            raise SensorSpecError(f"{self.channel}: range: low must be below high")

    def transform(self, t_ns, value):
        return min(max(value, self.params["low"]), self.params["high"])


@register_sensor_kind("resolution")
class Quantiser(SensorElement):
    """Mid-tread quantiser of `step`; as a fault (`start` > 0) it is the resolution loss from that time on, and
    the channel's own quantiser stands aside while it is active."""

    stage = 50
    parameters = {"step": None}

    def validate(self):
        self._positive("step")

    def transform(self, t_ns, value):
        step = self.params["step"]
        return round(value / step) * step


@register_sensor_kind("stuck_at")
class StuckAt(SensorElement):
    """Holds `value`, or the first value of the window when no value is given."""

    stage = 60
    parameters = {"value": math.nan}

    def validate(self):
        self._held: float | None = None

    def transform(self, t_ns, value):
        if not math.isnan(self.params["value"]):
            return self.params["value"]
        if self._held is None:
            self._held = value
        return self._held


@register_sensor_kind("delay")
class Delay(SensorElement):
    """The value of `samples` samples ago (the first samples repeat the first value)."""

    stage = 70
    parameters = {"samples": None}

    def validate(self):
        samples = self.params["samples"]
        if samples < 1 or samples != int(samples):
            raise SensorSpecError(f"{self.channel}: delay: samples = {samples} must be a whole number ≥ 1")
        self._buffer: deque[float] = deque(maxlen=int(samples) + 1)

    def transform(self, t_ns, value):
        if not self._buffer:
            self._buffer.extend([value] * int(self.params["samples"]))
        self._buffer.append(value)
        return self._buffer[0]


@register_sensor_kind("dropout")
class Dropout(SensorElement):
    """No reading (NaN): the sensor frame carries the signal's DBC "not available" value. With `probability` < 1,
    each sample drops at random."""

    stage = 80
    parameters = {"probability": 1.0}

    def validate(self):
        if not 0 <= self.params["probability"] <= 1:
            raise SensorSpecError(f"{self.channel}: dropout: probability must lie in [0, 1]")

    def transform(self, t_ns, value):
        if self.params["probability"] >= 1.0 or self.rng.random() < self.params["probability"]:
            return math.nan
        return value
