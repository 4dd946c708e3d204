"""Per-sample state estimation shared by the detectors (MODELS.md §3, "Production detectors"): θ from the length
changes, the cascaded low-pass, backward-difference rates, the tendon moment; a dropout holds the estimate."""
from __future__ import annotations

import math
from collections.abc import Sequence

from contact.kinematics import (Jacobian, jacobian, jacobian_times, tendon_moment, theta_from_length_changes,
                                tip_position)
from contact.presets import Preset

NAN = math.nan


class LowPassTrack:
    """A group of signals sampled together: cascaded first-order low-pass y ← a·y + (1 − a)·x per stage.

    A missing or non-finite sample leaves the track untouched (invalid). When data returns after a gap of
    k ≤ `bridge` samples, the filters are first stepped through the k linearly interpolated samples, so no step is
    fed to them; after a longer gap the track restarts (filters set to the new sample, rates zero). `run` counts
    the consecutive valid samples before the current one (a window spanning no gap needs run ≥ its length) and
    `age` the samples since the last (re)start (filtered rates have settled once age ≥ warmup)."""

    __slots__ = ("a", "b", "stages", "bridge", "raw", "filtered", "previous_raw", "previous_filtered",
                 "valid", "run", "age", "last", "start", "_state")

    def __init__(self, width: int, coefficient: float, stages: int, bridge: int):
        self.a = coefficient
        self.b = 1.0 - coefficient
        self.stages = stages
        self.bridge = bridge
        self.raw = self.filtered = self.previous_raw = self.previous_filtered = [NAN] * width
        self.valid = False
        self.run = 0          # consecutive valid samples before the current one
        self.age = 0          # samples since the last (re)start
        self.last: int | None = None
        self.start = 0
        self._state: list[list[float]] = []

    def update(self, n: int, values: list[float] | None) -> bool:
        """Feed sample n (None: missing/invalid); returns whether it was valid."""
        if values is None:
            self.valid = False
            return False
        gap = None if self.last is None else n - self.last - 1
        if gap is None or gap > self.bridge:
            self._restart(n, values)
        else:
            if gap:
                self._bridge(gap, values)
            self._advance(values)
            self.run = self.run + 1 if gap == 0 else 0
        self.last = n
        self.age = n - self.start
        self.valid = True
        return True

    def _bridge(self, gap: int, values: list[float]) -> None:
        last = self.raw
        for j in range(1, gap + 1):
            f = j / (gap + 1)
            self._advance([p + (v - p) * f for p, v in zip(last, values)])

    def _advance(self, x: list[float]) -> None:
        self.previous_raw, self.previous_filtered = self.raw, self.filtered
        self.raw = x
        self.filtered = self._filter(x)

    def _restart(self, n: int, x: list[float]) -> None:
        self._state = [list(x) for _ in range(self.stages)]
        self.raw = x
        self.filtered = self._filter(x)
        self.previous_raw, self.previous_filtered = self.raw, self.filtered
        self.start = n
        self.run = 0

    def _filter(self, x: list[float]) -> list[float]:
        a, b = self.a, self.b
        state = self._state
        # each stage gets a new list, so the `filtered` list handed out earlier never changes under its reader
        for k, y in enumerate(state):
            x = state[k] = [a * yi + b * xi for yi, xi in zip(y, x)]
        return x


class SampleClock:
    """Sample numbers from sample times: n = round((t − t0)/T_s) from the first finite t; −1 for a non-finite t."""

    __slots__ = ("sample_time", "_t0")

    def __init__(self, sample_time: float):
        self.sample_time = sample_time
        self._t0: float | None = None

    def __call__(self, t: float) -> int:
        if not math.isfinite(t):
            return -1
        if self._t0 is None:
            self._t0 = t
        return round((t - self._t0) / self.sample_time)


class SampleState:
    """What the detectors see of one sample (SI units; `theta_f`, `dtheta_f`, `jacobian` are the filtered ones)."""

    __slots__ = ("t", "n", "valid", "run", "settled", "theta", "theta_f", "dtheta_f", "jacobian", "lengths",
                 "lengths_f", "length_rate", "length_rate_f", "tensions_valid", "tensions_settled",
                 "tension_moment", "tension_moment_f")

    def __init__(self) -> None:
        self.t = NAN
        self.n = -1
        self.valid = False                  # the lengths of this sample were usable
        self.run = 0                        # consecutive valid length samples before this one
        self.settled = False                # filtered length rates have settled since the last restart
        self.theta: tuple[float, float] = (NAN, NAN)
        self.theta_f: tuple[float, float] = (NAN, NAN)
        self.dtheta_f: tuple[float, float] = (NAN, NAN)
        self.jacobian: Jacobian = (NAN,) * 6
        self.lengths: tuple[float, float, float] = (NAN, NAN, NAN)
        self.lengths_f: tuple[float, float, float] = (NAN, NAN, NAN)
        self.length_rate: tuple[float, float, float] = (NAN, NAN, NAN)      # raw; meaningful when run >= 1
        self.length_rate_f: tuple[float, float, float] = (NAN, NAN, NAN)
        self.tensions_valid = False
        self.tensions_settled = False
        self.tension_moment: tuple[float, float] = (NAN, NAN)              # R Uᵀ T_meas [N·m]
        self.tension_moment_f: tuple[float, float] = (NAN, NAN)

    @property
    def bends(self) -> tuple[float, float]:
        """The pose a goal tracker works in: the filtered bend."""
        return self.theta_f

    @property
    def section_lengths(self) -> None:
        """An inextensible section's length is the model's, not an estimate."""
        return None

    @property
    def dim_rates(self) -> tuple[float, float]:
        """The rates whose change the DIM weighs: the filtered θ̇."""
        return self.dtheta_f

    def dim_velocity(self, change) -> tuple[float, float, float]:
        """The tip velocity of a rate change: J_θ Δθ̇."""
        return jacobian_times(self.jacobian, change[0], change[1])


class SampledEstimator:
    """The sample loop every estimator shares: a sample's number from its time, a sample at or before an earlier one
    ignored (marked invalid), then the lengths and the efforts (tensions or pressures) each into their own track.
    A subclass sets `state`, `sample_time` and `_clock` and writes `_update_lengths` and `_update_efforts`."""

    _last_n = -1

    def update(self, t: float, lengths: Sequence[float] | None, efforts: Sequence[float] | None):
        """One sample at time t [s]: the length changes [m] and the efforts, None (or NaN) when missing."""
        n = self._clock(t)
        state = self.state
        state.t, state.n = t, n
        fresh = n > self._last_n
        if fresh:
            self._last_n = n
        self._update_lengths(state, n, lengths if fresh else None)
        self._update_efforts(state, n, efforts if fresh else None)
        return state


class Estimator(SampledEstimator):
    """Turns each sample (time, dL_1..3, T_1..3) into a SampleState; one instance per section."""

    def __init__(self, preset: Preset):
        settings, model = preset.settings, preset.model
        a, stages, bridge = settings.filter_coefficient, settings.filter_stages, settings.bridge
        self.sample_time = settings.sample_time
        self.warmup = settings.warmup
        self.s = model.s
        self.R = model.R
        self.lengths = LowPassTrack(5, a, stages, bridge)    # θx, θy, dL_1, dL_2, dL_3
        self.tensions = LowPassTrack(2, a, stages, bridge)   # R Uᵀ T
        self.state = SampleState()
        self._clock = SampleClock(self.sample_time)


    def tip_position(self) -> tuple[float, float, float]:
        """The tip at the filtered bend (NaN while the lengths are not valid)."""
        theta = self.state.theta_f if self.state.valid else (NAN, NAN)
        return tuple(tip_position(self.s, *theta))  # type: ignore[return-value]

    def commanded(self, values: Sequence[float]) -> None:
        """The node's latest commands: the Tendril's detectors do not use them."""

    def _update_lengths(self, state: SampleState, n: int, lengths: Sequence[float] | None) -> None:
        track = self.lengths
        values = None
        if lengths is not None:
            dL1, dL2, dL3 = lengths
            if math.isfinite(dL1 + dL2 + dL3):
                values = [*theta_from_length_changes(self.R, dL1, dL2, dL3), dL1, dL2, dL3]
        state.valid = track.update(n, values)
        if not state.valid:
            return
        Ts = self.sample_time
        raw, f, pr, pf = track.raw, track.filtered, track.previous_raw, track.previous_filtered
        state.run = track.run
        state.settled = track.age >= self.warmup
        state.theta = (raw[0], raw[1])
        state.theta_f = (f[0], f[1])
        state.dtheta_f = ((f[0] - pf[0]) / Ts, (f[1] - pf[1]) / Ts)
        state.jacobian = jacobian(self.s, f[0], f[1])
        state.lengths = (raw[2], raw[3], raw[4])
        state.lengths_f = (f[2], f[3], f[4])
        state.length_rate = ((raw[2] - pr[2]) / Ts, (raw[3] - pr[3]) / Ts, (raw[4] - pr[4]) / Ts)
        state.length_rate_f = ((f[2] - pf[2]) / Ts, (f[3] - pf[3]) / Ts, (f[4] - pf[4]) / Ts)

    def _update_efforts(self, state: SampleState, n: int, tensions: Sequence[float] | None) -> None:
        track = self.tensions
        values = None
        if tensions is not None:
            T1, T2, T3 = tensions
            if math.isfinite(T1 + T2 + T3):
                values = list(tendon_moment(self.R, T1, T2, T3))
        state.tensions_valid = track.update(n, values)
        if state.tensions_valid:
            state.tensions_settled = track.age >= self.warmup
            state.tension_moment = (track.raw[0], track.raw[1])
            state.tension_moment_f = (track.filtered[0], track.filtered[1])
