"""The detectors vectorised over a recorded run (numpy, scipy.signal.lfilter): the same gap, bridging and restart
rules as contact.estimation and the same arithmetic as contact.detectors, so the outputs match the online path."""
from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.signal import lfilter

from contact.detectors import DETECTORS, ObserverTerms, lost_wrench_residual, tip_weight
from contact.kinematics import (jacobian_array, jacobian_rates_array, jacobian_times, tendon_moment,
                                theta_from_length_changes)
from contact.presets import Preset

Output = tuple[np.ndarray, np.ndarray | None]      # values (N,), direction (N, 3) or None
OFFLINE: dict[str, Callable[[OfflineEstimate], Output]] = {}


def offline_detector(detector_id: str) -> Callable:
    """Registers the vectorised twin of an online detector."""
    def register(function: Callable[[OfflineEstimate], Output]) -> Callable[[OfflineEstimate], Output]:
        if detector_id not in DETECTORS["tendril"]:  # the offline twins are the Tendril's
            raise ValueError(f"offline detector {detector_id!r} has no online detector")
        OFFLINE[detector_id] = function
        return function
    return register


@dataclass(frozen=True)
class Track:
    """One signal group at its valid rows: what contact.estimation.LowPassTrack holds at each of them."""

    rows: np.ndarray                # indices of the valid input rows
    n: np.ndarray                   # their sample indices
    raw: np.ndarray                 # (K, width)
    filtered: np.ndarray            # (K, width)
    previous_filtered: np.ndarray   # (K, width): the filter output one sample before
    run: np.ndarray                 # consecutive valid samples before each one
    age: np.ndarray                 # samples since the last restart

    def positions(self, size: int) -> np.ndarray:
        """For each input row, its index among the valid rows, or −1."""
        out = np.full(size, -1, dtype=np.int64)
        out[self.rows] = np.arange(self.rows.size)
        return out


def sample_indices(times: np.ndarray, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample index n of each row and whether the row is fresh (later than every earlier row), as online."""
    times = np.asarray(times, dtype=float)
    finite = np.isfinite(times)
    n = np.full(times.shape, -1, dtype=np.int64)
    if np.any(finite):
        t0 = times[np.argmax(finite)]
        n[finite] = np.rint((times[finite] - t0) / sample_time).astype(np.int64)
    before = np.maximum.accumulate(np.concatenate(([-1], n[:-1])))
    return n, n > before


def track(n: np.ndarray, values: np.ndarray, valid: np.ndarray, coefficient: float, stages: int,
          bridge: int) -> Track:
    """The vectorised LowPassTrack over all rows (values (N, width); rows with valid False are gaps)."""
    rows = np.flatnonzero(valid)
    n_valid, x = n[rows], np.asarray(values, dtype=float)[rows]
    if rows.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Track(rows, n_valid, x, x.copy(), x.copy(), empty, empty)
    gaps = np.diff(n_valid) - 1
    restart = np.concatenate(([True], gaps > bridge))
    new_block = np.concatenate(([True], gaps != 0))
    filtered = np.empty_like(x)
    previous = np.empty_like(x)
    starts = np.flatnonzero(restart)
    for first, end in zip(starts, np.append(starts[1:], rows.size)):
        filtered[first:end], previous[first:end] = _filter_segment(n_valid[first:end], x[first:end],
                                                                   coefficient, stages)
    run = n_valid - n_valid[_last_true(new_block)]
    age = n_valid - n_valid[_last_true(restart)]
    return Track(rows, n_valid, x, filtered, previous, run, age)


def _last_true(flags: np.ndarray) -> np.ndarray:
    """For each position, the index of the latest True at or before it."""
    return np.maximum.accumulate(np.where(flags, np.arange(flags.size), 0))


def _filter_segment(n: np.ndarray, x: np.ndarray, a: float, stages: int) -> tuple[np.ndarray, np.ndarray]:
    slots = n - n[0]
    grid = _bridged_grid(slots, x)
    y = np.ascontiguousarray(grid.T)
    zi = (a * x[0])[:, None]
    for _ in range(stages):
        y = lfilter([1.0 - a], [1.0, -a], y, axis=-1, zi=zi)[0]
    y = y.T
    previous = y[np.maximum(slots - 1, 0)]
    return y[slots], previous


def _bridged_grid(slots: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Every sample slot of a segment; missing ones linearly interpolated as LowPassTrack bridges them."""
    size = int(slots[-1]) + 1
    if size == slots.size:
        return x
    grid = np.empty((size, x.shape[1]))
    grid[slots] = x
    present = np.zeros(size, dtype=bool)
    present[slots] = True
    index = np.arange(size)
    before = np.maximum.accumulate(np.where(present, index, 0))
    after = np.minimum.accumulate(np.where(present, index, size)[::-1])[::-1]
    gap = ~present
    fraction = (index[gap] - before[gap]) / (after[gap] - before[gap])
    p, v = grid[before[gap]], grid[after[gap]]
    grid[gap] = p + (v - p) * fraction[:, None]
    return grid


class OfflineEstimate:
    """The estimation of a whole run: the length and tension tracks and what the detectors derive from them."""

    def __init__(self, preset: Preset, times: np.ndarray, lengths: np.ndarray, tensions: np.ndarray):
        self.preset = preset
        self.size = len(times)
        self.sample_time = preset.settings.sample_time
        self._n, self._fresh = sample_indices(times, self.sample_time)
        self._lengths = np.asarray(lengths, dtype=float).reshape(self.size, 3)
        self._tensions = np.asarray(tensions, dtype=float).reshape(self.size, 3)

    @cached_property
    def lengths(self) -> Track:
        """θx, θy, dL_1, dL_2, dL_3."""
        dL = self._lengths
        theta = theta_from_length_changes(self.preset.model.R, dL[:, 0], dL[:, 1], dL[:, 2])
        return self._track(np.column_stack((*theta, dL)), dL)

    @cached_property
    def tensions(self) -> Track:
        """R Uᵀ T."""
        T = self._tensions
        return self._track(np.column_stack(tendon_moment(self.preset.model.R, T[:, 0], T[:, 1], T[:, 2])), T)

    def _track(self, values: np.ndarray, measured: np.ndarray) -> Track:
        with np.errstate(invalid="ignore", over="ignore"):
            usable = self._fresh & np.isfinite(measured[:, 0] + measured[:, 1] + measured[:, 2])
        settings = self.preset.settings
        return track(self._n, values, usable, settings.filter_coefficient, settings.filter_stages, settings.bridge)

    @cached_property
    def settled(self) -> np.ndarray:
        return self.lengths.age >= self.preset.settings.warmup

    @cached_property
    def theta_f(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lengths.filtered[:, 0], self.lengths.filtered[:, 1]

    @cached_property
    def dtheta_f(self) -> tuple[np.ndarray, np.ndarray]:
        f, p = self.lengths.filtered, self.lengths.previous_filtered
        Ts = self.sample_time
        return (f[:, 0] - p[:, 0]) / Ts, (f[:, 1] - p[:, 1]) / Ts

    @cached_property
    def jacobian(self) -> tuple[np.ndarray, ...]:
        return jacobian_array(self.preset.model.s, *self.theta_f)

    @cached_property
    def tension_index(self) -> np.ndarray:
        """For each valid length row, its index in the tension track, or −1 where that row's tensions are unusable."""
        return self.tensions.positions(self.size)[self.lengths.rows]

    def output(self, length_index: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Values at some of the length track's valid rows, as an (N,) array with NaN elsewhere."""
        out = np.full(self.size, np.nan)
        out[self.lengths.rows[length_index]] = values
        return out


def _norm(x, y, z=None):
    return np.sqrt(x * x + y * y) if z is None else np.sqrt(x * x + y * y + z * z)


@offline_detector("lw")
def lost_wrench(est: OfflineEstimate) -> Output:
    T = est.tensions
    k = np.flatnonzero(est.tension_index >= 0)
    j = est.tension_index[k]
    model = est.preset.model
    J = tuple(c[k] for c in est.jacobian)
    rx, ry = lost_wrench_residual(model.K_b, tip_weight(model), T.raw[j, 0], T.raw[j, 1],
                                  est.theta_f[0][k], est.theta_f[1][k], J)
    return est.output(k, _norm(rx, ry)), None


@offline_detector("lvn_raw")
def length_velocity_norm_raw(est: OfflineEstimate) -> Output:
    L = est.lengths
    k = np.flatnonzero(L.run >= 1)
    Ts = est.sample_time
    rate = (L.raw[k, 2:5] - L.raw[k - 1, 2:5]) / Ts
    return est.output(k, _norm(rate[:, 0], rate[:, 1], rate[:, 2])), None


@offline_detector("lvn")
def length_velocity_norm(est: OfflineEstimate) -> Output:
    L = est.lengths
    k = np.flatnonzero(est.settled)
    rate = (L.filtered[k, 2:5] - L.previous_filtered[k, 2:5]) / est.sample_time
    return est.output(k, _norm(rate[:, 0], rate[:, 1], rate[:, 2])), None


@offline_detector("dim")
def dynamic_impact_model(est: OfflineEstimate) -> Output:
    settings = est.preset.settings
    w = settings.dim_window
    k = np.flatnonzero(est.settled & (est.lengths.run >= w))
    dqx, dqy = est.dtheta_f
    J = tuple(c[k] for c in est.jacobian)
    vx, vy, vz = jacobian_times(J, dqx[k] - dqx[k - w], dqy[k] - dqy[k - w])
    norm = _norm(vx, vy, vz)
    scale = est.preset.model.m_tip / (w * settings.sample_time)
    direction = np.zeros((k.size, 3))
    moving = norm > 0.0
    direction[moving] = np.column_stack((vx, vy, vz))[moving] / norm[moving, None]
    full = np.full((est.size, 3), np.nan)
    full[est.lengths.rows[k]] = direction
    return est.output(k, scale * norm), full


@offline_detector("mo")
def momentum_observer(est: OfflineEstimate) -> Output:
    L, T = est.lengths, est.tensions
    ok = est.settled & (est.tension_index >= 0)
    ok[ok] = T.age[est.tension_index[ok]] >= est.preset.settings.warmup
    k = np.flatnonzero(ok)
    if k.size == 0:
        return np.full(est.size, np.nan), None
    j = est.tension_index[k]
    terms = ObserverTerms(est.preset.model, jacobian_rates_array)
    J = tuple(c[k] for c in est.jacobian)
    dqx, dqy = est.dtheta_f[0][k], est.dtheta_f[1][k]
    px, py, fx, fy = terms.evaluate(T.filtered[j, 0], T.filtered[j, 1], est.theta_f[0][k], est.theta_f[1][k],
                                    dqx, dqy, J)
    settings = est.preset.settings
    K, Ts = settings.mo_gain, settings.sample_time
    ux = K * ((px[1:] - px[:-1]) - Ts * fx[1:])
    uy = K * ((py[1:] - py[:-1]) - Ts * fy[1:])
    anchors = np.concatenate(([True], np.diff(L.n[k]) != 1))
    rx = _anchored_recursion(np.concatenate(([0.0], ux)), anchors, 1.0 - K * Ts)
    ry = _anchored_recursion(np.concatenate(([0.0], uy)), anchors, 1.0 - K * Ts)
    a = settings.mo_filter_coefficient
    if a is not None:
        rx, ry = _two_stages(rx, a), _two_stages(ry, a)
    return est.output(k, _norm(rx, ry)), None


def _two_stages(values: np.ndarray, a: float) -> np.ndarray:
    """contact.detectors.ResidualFilter over the evaluated samples: two first-order stages, from zero."""
    once = lfilter([1.0 - a], [1.0, -a], values)
    return lfilter([1.0 - a], [1.0, -a], once)


def _anchored_recursion(u: np.ndarray, anchors: np.ndarray, decay: float) -> np.ndarray:
    """r_k = u_k + decay·r_{k−1}, except at anchors, where r keeps the previous value (0 at the start)."""
    r = np.empty_like(u)
    last = 0.0
    starts = np.flatnonzero(anchors)
    for first, end in zip(starts, np.append(starts[1:], u.size)):
        r[first] = last
        if end > first + 1:
            r[first + 1:end] = lfilter([1.0], [1.0, -decay], u[first + 1:end], zi=[decay * last])[0]
        last = r[end - 1]
    return r


@dataclass(frozen=True)
class OfflineResult:
    """Each detector's output per input row (NaN where invalid), and the directions where a detector has one."""

    values: dict[str, np.ndarray]
    directions: dict[str, np.ndarray]


def run_offline(preset: Preset, times: np.ndarray, lengths: np.ndarray, tensions: np.ndarray,
                ids: Iterable[str] | None = None) -> OfflineResult:
    """All detectors of `preset` (or `ids`) over a run: times (N,) [s], lengths dL (N, 3) [m], tensions (N, 3) [N]."""
    wanted = list(preset.thresholds if ids is None else ids)
    unknown = [i for i in wanted if i not in OFFLINE]
    if unknown:
        raise ValueError(f"no offline detector for {', '.join(unknown)} (have: {', '.join(OFFLINE)})")
    estimate = OfflineEstimate(preset, times, lengths, tensions)
    values, directions = {}, {}
    for detector_id in wanted:
        values[detector_id], direction = OFFLINE[detector_id](estimate)
        if direction is not None:
            directions[detector_id] = direction
    return OfflineResult(values, directions)
