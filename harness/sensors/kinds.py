"""Sensor-chain elements, one registered class per kind; each transforms one sample, has its own seeded random
stream and checks its own parameters (`check_parameters`, also at plan load). `stage` orders a channel's elements
the way a physical sensor does: errors of the quantity first, then the transducer (non-linearity, noise,
saturation, quantiser), then the digital faults (stuck, delay, dropout)."""
from __future__ import annotations

import math
import random
from collections import deque
from typing import ClassVar, Mapping

from harness import _kernel
from harness.parameters import ParameterError, check_names, in_range, not_negative, positive, probability, whole
from harness.registry import registrar

SENSOR_KINDS: dict[str, type["SensorElement"]] = {}
S_PER_NS = 1e-9
MAX_DELAY_SAMPLES = 1_000_000        # a delay fault's longest history (its buffer is preallocated)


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
        try:
            self.params = self.check_parameters(params)
        except ParameterError as error:
            raise SensorSpecError(f"{channel}: {self.kind}: {error}") from None
        self.setup()

    @classmethod
    def check_parameters(cls, given: Mapping[str, float]) -> dict[str, float]:
        """The kind's parameters, defaults filled in, if every one is known, given when required, finite and in
        its range; else a ParameterError naming it (the plan loader reports it under the fault's key)."""
        check_names(cls.kind, cls.parameters, given)
        # floats throughout, so an integer parameter computes as the compiled chain's doubles do
        params = {k: float(v) for k, v in {**{k: v for k, v in cls.parameters.items() if v is not None},
                                            **given}.items()}
        cls.check(params)
        return params

    @classmethod
    def check(cls, params: Mapping[str, float]) -> None:
        """The ranges of the kind's parameters (they are known, present and finite here)."""

    def setup(self) -> None:
        """The element's state, once its parameters are checked."""

    def active(self, t_ns: int) -> bool:
        return t_ns >= self.start_ns and (self.end_ns is None or t_ns < self.end_ns)

    def apply(self, t_ns: int, value: float) -> float:
        return self.transform(t_ns, value) if self.active(t_ns) else value

    def transform(self, t_ns: int, value: float) -> float:
        raise NotImplementedError

    def compiled_form(self) -> tuple:
        """The element as harness._kernel.PlantSide takes it: (kind, parameters in the compiled kind's order,
        start_ns, end_ns or -1, its random stream's state, resolution overrides). KeyError: no compiled form."""
        order = _kernel.sensor_kind_parameters(self.kind)
        return (self.kind, tuple(self.params[name] for name in order), self.start_ns,
                -1 if self.end_ns is None else self.end_ns, self.rng.getstate(), ())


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

    @classmethod
    def check(cls, params):
        not_negative(params, "random_walk")

    def setup(self):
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

    @classmethod
    def check(cls, params):
        positive(params, "full_scale")
        in_range(params, "fraction", -1.0, 1.0)

    def transform(self, t_ns, value):
        full_scale = self.params["full_scale"]
        x = value / full_scale
        return value + self.params["fraction"] * full_scale * (3 * math.sqrt(3) / 2) * x * (x * x - 1)


@register_sensor_kind("noise")
class WhiteNoise(SensorElement):
    stage = 30
    parameters = {"sigma": None}

    @classmethod
    def check(cls, params):
        not_negative(params, "sigma")

    def transform(self, t_ns, value):
        return value + self.rng.gauss(0.0, self.params["sigma"])


@register_sensor_kind("spikes")
class Spikes(SensorElement):
    """With `probability` per sample, add ±`amplitude` (sign at random)."""

    stage = 35
    parameters = {"probability": None, "amplitude": None}

    @classmethod
    def check(cls, params):
        probability(params, "probability")

    def transform(self, t_ns, value):
        if self.rng.random() < self.params["probability"]:
            return value + (self.params["amplitude"] if self.rng.random() < 0.5 else -self.params["amplitude"])
        return value


@register_sensor_kind("range")
class Saturation(SensorElement):
    stage = 40
    parameters = {"low": None, "high": None}

    @classmethod
    def check(cls, params):
        if not params["low"] < params["high"]:
            raise ParameterError("high", f"must be above low ({params['low']!r})", params["high"])

    def transform(self, t_ns, value):
        return min(max(value, self.params["low"]), self.params["high"])


@register_sensor_kind("resolution")
class Quantiser(SensorElement):
    """Mid-tread quantiser of `step`; as a fault (`start` > 0) it is the resolution loss from that time on, and
    the channel's own quantiser stands aside while it is active."""

    stage = 50
    parameters = {"step": None}

    @classmethod
    def check(cls, params):
        positive(params, "step")

    def transform(self, t_ns, value):
        step = self.params["step"]
        return round(value / step) * step


@register_sensor_kind("stuck_at")
class StuckAt(SensorElement):
    """Holds `value`, or the first value of the window when no value is given."""

    stage = 60
    parameters = {"value": math.nan}

    def setup(self):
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

    @classmethod
    def check(cls, params):
        whole(params, "samples", 1, MAX_DELAY_SAMPLES)

    def setup(self):
        samples = self.params["samples"]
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

    @classmethod
    def check(cls, params):
        probability(params, "probability")

    def transform(self, t_ns, value):
        if self.params["probability"] >= 1.0 or self.rng.random() < self.params["probability"]:
            return math.nan
        return value
