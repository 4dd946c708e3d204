"""The contact detectors (MODELS.md §3, §6), one class per DESIGN.md detector id in each robot's DETECTORS registry
(a robot's `mo` is not the Tendril's `mo`); the Tendril's model arithmetic takes floats or arrays alike, so
contact.offline runs the very same expressions. The OctArm's own detectors are in contact.muscles."""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import ClassVar

from contact.estimation import SampleState
from contact.kinematics import Jacobian, Number, jacobian_rates, jacobian_times, jacobian_transpose_times
from contact.presets import Preset, TendrilModel

NAN = math.nan
NAN3 = (NAN, NAN, NAN)

DETECTORS: dict[str, dict[str, type[Detector]]] = {}   # robot -> DESIGN.md detector id -> class


def register_detector(detector_id: str, robots: tuple[str, ...] = ("tendril",)
                      ) -> Callable[[type[Detector]], type[Detector]]:
    """Class decorator: registers a Detector subclass under its DESIGN.md detector id for each of `robots`."""
    def register(cls: type[Detector]) -> type[Detector]:
        for robot in robots:
            table = DETECTORS.setdefault(robot, {})
            if detector_id in table:
                raise ValueError(f"detector {detector_id!r} is already registered for the {robot} "
                                 f"({table[detector_id].__name__})")
            table[detector_id] = cls
        cls.id = detector_id
        return cls
    return register


def build_detectors(preset: Preset, ids: Iterable[str] | None = None) -> dict[str, Detector]:
    """The detectors a preset lists thresholds for (or just `ids`), in the robot's registry order."""
    registry = DETECTORS.get(preset.robot, {})
    wanted = list(preset.thresholds if ids is None else ids)
    unknown = [i for i in wanted if i not in registry]
    if unknown:
        raise ValueError(f"preset {preset.name!r}: no {preset.robot} detector registered for {', '.join(unknown)} "
                         f"(registered: {', '.join(registry)})")
    return {i: registry[i](preset) for i in registry if i in wanted}


class Detector:
    """Base: `update(state)` returns the output (NaN when the state does not allow one), kept as `.value`;
    `.above` is value > threshold (never for NaN)."""

    id: ClassVar[str] = ""
    unit: ClassVar[str] = ""
    impulse_duration: float | None = None     # s; value × this is an impulse [N·s] (the DIM only)

    def __init__(self, preset: Preset, threshold: float | None = None):
        self.threshold = preset.threshold(self.id) if threshold is None else float(threshold)
        self.value = NAN
        self.above = False

    def update(self, state: SampleState) -> float:
        value = self._evaluate(state)
        self.value = value
        self.above = value > self.threshold
        return value

    def _evaluate(self, state: SampleState) -> float:
        raise NotImplementedError


# --- shared model arithmetic (floats or arrays) ---------------------------------------------------------------------
def tip_weight(model: TendrilModel) -> tuple[float, float, float]:
    """m_t g⃗ [N]."""
    return model.m_tip * model.g[0], model.m_tip * model.g[1], model.m_tip * model.g[2]


def lost_wrench_residual(K_b: float, weight: tuple[float, float, float], Qx: Number, Qy: Number, tx: Number,
                         ty: Number, J: Jacobian) -> tuple[Number, Number]:
    """R Uᵀ T_meas − (K_b θ − J_θᵀ m_t g⃗) [N·m] (MODELS.md §3, D4); weight = m_t g⃗."""
    gx, gy = jacobian_transpose_times(J, weight[0], weight[1], weight[2])
    return Qx - K_b * tx + gx, Qy - K_b * ty + gy


class ObserverTerms:
    """The momentum observer's model terms (MODELS.md §6) for the tip mass: p = M(θ)θ̇ and τ + β with
    τ = R Uᵀ T − K_b θ − B θ̇, β = ∂T/∂θ + J_θᵀ m g⃗ (= −∇V), where T = ½ m|J_θ θ̇|² and
    ∂T/∂θ_k = m (J_θ θ̇)·(∂J_θ/∂θ_k θ̇) in closed form."""

    def __init__(self, model: TendrilModel, rates_of: Callable = jacobian_rates):
        self.model = model
        self.rates_of = rates_of
        self.weight = tip_weight(model)

    def evaluate(self, Qx: Number, Qy: Number, tx: Number, ty: Number, dqx: Number, dqy: Number,
                 J: Jacobian) -> tuple[Number, Number, Number, Number]:
        """(p_x, p_y, (τ + β)_x, (τ + β)_y) at one sample: p = m J_θᵀ J_θ θ̇ and
        τ + β = (R Uᵀ T − K_b θ + J_θᵀ m g⃗) − B θ̇ + ∂T/∂θ, with ∂T/∂θ_k = m (J_θ θ̇)·(∂J_θ/∂θ_k θ̇)."""
        model = self.model
        m = model.m_tip
        vx, vy, vz = jacobian_times(J, dqx, dqy)
        px, py = jacobian_transpose_times(J, vx, vy, vz)
        (ax, ay, az), (bx, by, bz) = self.rates_of(model.s, tx, ty, dqx, dqy)
        sx, sy = lost_wrench_residual(model.K_b, self.weight, Qx, Qy, tx, ty, J)
        return (m * px, m * py,
                sx - model.B * dqx + m * (vx * ax + vy * ay + vz * az),
                sy - model.B * dqy + m * (vx * bx + vy * by + vz * bz))


class ResidualFilter:
    """Two cascaded first-order stages on an observer's residual vector (`mo_filter_corner`; identity without it).

    In the observer's linear range this equals running its inputs through a slower filter: it trades some latency
    (on the Tendril at 6 Hz, 27 ms median against 13 ms) for the quantisation noise the backward-difference rates
    carry into p = M q̇ (docs/findings.md, "The Tendril held static, without a dead time"). The state starts at
    zero, as the residual does, and advances with every sample the observer evaluates."""

    __slots__ = ("coefficient", "_stages")

    def __init__(self, width: int, coefficient: float | None):
        self.coefficient = coefficient
        self._stages = [[0.0] * width, [0.0] * width]

    def start_at(self, values: Sequence[float]) -> None:
        """Both stages at `values`, as if they had always been there (a signal that does not start at zero)."""
        self._stages = [list(values), list(values)]

    def __call__(self, residual: Sequence[float]) -> Sequence[float]:
        a = self.coefficient
        if a is None:
            return residual
        gain = 1.0 - a
        x = residual
        for k, y in enumerate(self._stages):
            x = self._stages[k] = [a * yi + gain * xi for yi, xi in zip(y, x)]
        return x


# --- the detectors ---------------------------------------------------------------------------------------------------
@register_detector("lw")
class LostWrench(Detector):
    """‖R Uᵀ T_meas − (K_b θ − J_θᵀ m_t g⃗)‖ [N·m]; model terms at the filtered θ, tensions as measured."""

    unit = "N.m"

    def __init__(self, preset: Preset, threshold: float | None = None):
        super().__init__(preset, threshold)
        self.stiffness = preset.model.K_b
        self.weight = tip_weight(preset.model)

    def _evaluate(self, state: SampleState) -> float:
        if not (state.valid and state.tensions_valid):
            return NAN
        Qx, Qy = state.tension_moment
        tx, ty = state.theta_f
        rx, ry = lost_wrench_residual(self.stiffness, self.weight, Qx, Qy, tx, ty, state.jacobian)
        return math.sqrt(rx * rx + ry * ry)


@register_detector("lvn_raw", robots=("tendril", "octarm"))
class LengthVelocityNormRaw(Detector):
    """‖dL_n − dL_{n−1}‖/T_s on the raw lengths [m/s] (paper 1, eq. 6): the section's three, the distal one's on a
    chain."""

    unit = "m/s"

    def _evaluate(self, state: SampleState) -> float:
        if not (state.valid and state.run >= 1):
            return NAN
        r1, r2, r3 = state.length_rate
        return math.sqrt(r1 * r1 + r2 * r2 + r3 * r3)


@register_detector("lvn", robots=("tendril", "octarm"))
class LengthVelocityNorm(Detector):
    """‖dL_n − dL_{n−1}‖/T_s on the low-passed lengths [m/s]."""

    unit = "m/s"

    def _evaluate(self, state: SampleState) -> float:
        if not (state.valid and state.settled):
            return NAN
        r1, r2, r3 = state.length_rate_f
        return math.sqrt(r1 * r1 + r2 * r2 + r3 * r3)


@register_detector("dim", robots=("tendril", "octarm"))
class DynamicImpactModel(Detector):
    """m ‖J(q_n)(q̇_n − q̇_{n−w})‖/(w T_s) [N] = m ‖Δv_tip‖/Δt at q_n (MODELS.md D3), over the coordinates of the
    (distal) section with its own J (`state.dim_rates`, `state.dim_velocity`); `.direction` is the unit vector of
    the velocity change (the force on the robot, base frame), NaN when invalid, zero when the change is zero."""

    unit = "N"

    def __init__(self, preset: Preset, threshold: float | None = None):
        super().__init__(preset, threshold)
        settings = preset.settings
        self.window = settings.dim_window
        self.impulse_duration = settings.dim_window * settings.sample_time
        self._scale = preset.model.dim_mass / self.impulse_duration
        self._rates: list[tuple[float, ...]] = [()] * (self.window + 1)   # filtered rates by sample index mod w + 1
        self.direction: tuple[float, float, float] = NAN3

    def _evaluate(self, state: SampleState) -> float:
        self.direction = NAN3
        if not state.valid:
            return NAN
        rates = state.dim_rates
        size = self.window + 1
        self._rates[state.n % size] = rates
        if not (state.settled and state.run >= self.window):
            return NAN
        old = self._rates[(state.n - self.window) % size]
        vx, vy, vz = state.dim_velocity([now - then for now, then in zip(rates, old)])
        norm = math.sqrt(vx * vx + vy * vy + vz * vz)
        self.direction = (vx / norm, vy / norm, vz / norm) if norm > 0.0 else (0.0, 0.0, 0.0)
        return self._scale * norm


@register_detector("mo")
class MomentumObserver(Detector):
    """Generalized-momentum observer ‖r‖ [N·m] (MODELS.md §6), in the incremental form of its discrete law:
    r_n = (1 − K_O T_s) r_{n−1} + K_O (p_n − p_{n−1} − T_s (τ_n + β_n)).

    Every input is filtered alike (θ, θ̇ and the tension moment R Uᵀ T), so in the linear range r is the ideal
    observer's output passed through the same low-pass: a step τ_ext = A crosses ε after −ln(1 − ε/A)/K_O
    unfiltered, and with the 2 × 30 Hz filter 8.2 / 10.5 / 11.3 ms later at ε/A = 0.2 / 0.5 / 0.8 (K_O = 50 1/s;
    the filter's mean delay is 9.6 ms). After any invalid sample it re-anchors: r keeps its last value and the
    integration resumes from the current momentum. `.residual` is the vector r; the output is ‖r‖ after the
    preset's residual filter (`mo_filter_corner`, none by default)."""

    unit = "N.m"

    def __init__(self, preset: Preset, threshold: float | None = None):
        super().__init__(preset, threshold)
        self.terms = ObserverTerms(preset.model)
        self.gain = preset.settings.mo_gain
        self.sample_time = preset.settings.sample_time
        self._decay = 1.0 - self.gain * self.sample_time
        self._output_filter = ResidualFilter(2, preset.settings.mo_filter_coefficient)
        self.residual: tuple[float, float] = (0.0, 0.0)
        self._momentum = (0.0, 0.0)
        self._last_n: int | None = None

    def _evaluate(self, state: SampleState) -> float:
        if not (state.valid and state.settled and state.tensions_valid and state.tensions_settled):
            self._last_n = None
            return NAN
        dqx, dqy = state.dtheta_f
        Qx, Qy = state.tension_moment_f
        tx, ty = state.theta_f
        px, py, fx, fy = self.terms.evaluate(Qx, Qy, tx, ty, dqx, dqy, state.jacobian)
        rx, ry = self.residual
        if self._last_n == state.n - 1:
            K, Ts, decay = self.gain, self.sample_time, self._decay
            ppx, ppy = self._momentum
            rx = K * ((px - ppx) - Ts * fx) + decay * rx
            ry = K * ((py - ppy) - Ts * fy) + decay * ry
            self.residual = (rx, ry)
        self._momentum = (px, py)
        self._last_n = state.n
        out_x, out_y = self._output_filter(self.residual)
        return math.sqrt(out_x * out_x + out_y * out_y)
