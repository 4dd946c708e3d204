"""A force gauge's sensing element: first-order lag, noise from its own seeded stream, tare, quantisation,
saturation and the peak, in newtons and integer-nanosecond virtual time; it knows nothing of any protocol."""
from __future__ import annotations

import math

from harness.bus.faults import seeded_random
from harness.bus.vtime import NS_PER_S
from harness.parameters import ParameterError, check_names, not_negative, positive

_DEFAULTS = {"resolution": 0.001, "noise": 0.002, "lag": 0.005, "range": 50.0}


class GaugeModel:
    """The reading a gauge shows for a true force: lagged (time constant `lag`, s), tared, plus Gaussian noise
    (std dev `noise`, N, one draw per update), rounded half-even to `resolution` (N), saturated at ±`range` (N)."""

    def __init__(self, resolution: float = 0.001, noise: float = 0.002, lag: float = 0.005, range: float = 50.0,
                 seed: int = 0, name: str = "gauge") -> None:
        given = {"resolution": resolution, "noise": noise, "lag": lag, "range": range}
        try:
            check_names("force gauge", _DEFAULTS, given)
            self.resolution = float(positive(given, "resolution"))
            self.noise = float(not_negative(given, "noise"))
            self.lag = float(not_negative(given, "lag"))
            self.range = float(positive(given, "range"))
        except ParameterError as error:
            raise ValueError(f"GaugeModel: {error}") from None
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ValueError(f"GaugeModel: seed = {seed!r} is not an integer")
        if not isinstance(name, str) or not name:
            raise ValueError(f"GaugeModel: name = {name!r} is not a non-empty string")
        self.seed, self.name = seed, name
        self._random = seeded_random(seed, name)
        self.t_ns = 0                   # the model's virtual time; it starts at rest at t = 0
        self.filtered = 0.0             # the lagged true force (N), before tare and noise
        self.zero = 0.0                 # the tare offset (N)
        self._noise_sample = 0.0        # this update's draw, kept so a tare between updates reuses it
        self.reading = 0.0
        self.peak = 0.0

    def update(self, t_ns: int, true_force: float) -> None:
        """Advance to `t_ns` with `true_force` (N) held since the last update; one noise draw."""
        if isinstance(t_ns, bool) or not isinstance(t_ns, int) or t_ns < self.t_ns:
            raise ValueError(f"GaugeModel.update: t_ns = {t_ns!r} is not an integer at or after {self.t_ns}")
        if isinstance(true_force, bool) or not isinstance(true_force, (int, float)) or not math.isfinite(true_force):
            raise ValueError(f"GaugeModel.update: true_force = {true_force!r} is not a finite number")
        self.filtered += self._lag_gain(t_ns - self.t_ns) * (true_force - self.filtered)
        self.t_ns = t_ns
        self._noise_sample = self._random.gauss(0.0, self.noise)
        self._show()
        if abs(self.reading) > abs(self.peak):
            self.peak = self.reading

    def tare(self) -> None:
        """Make the current filtered value the zero; the peak restarts from the new reading (an old peak was
        measured from the old zero)."""
        self.zero = self.filtered
        self._show()
        self.peak = self.reading

    def reset_peak(self) -> None:
        """Restart the peak from the current reading."""
        self.peak = self.reading

    def _lag_gain(self, dt_ns: int) -> float:
        # The exact solution of a first-order lag over dt for an input held constant: any step size, same answer.
        if self.lag == 0.0:
            return 1.0
        return -math.expm1(-dt_ns / NS_PER_S / self.lag)

    def _show(self) -> None:
        value = self.filtered - self.zero + self._noise_sample
        shown = round(value / self.resolution) * self.resolution
        self.reading = min(self.range, max(-self.range, shown))
