"""The arm's estimator and contact detectors (MODELS.md §4c, §6, paper 2 §4): the link angles q̂ = θ − τ_J/K_J, the
external torques τ_ext = τ_g(q̂) − τ_meas against a slowly tracked sensor bias, and the `torque`, `torque_rate` and
`mo` detectors of the arm's registry."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass


from contact.arm_model import JOINTS, ArmKinematics
from contact.detectors import NAN, Detector, ResidualFilter, register_detector
from contact.presets import Preset

#: s, time constant of the bias tracker on τ_ext: slow beside a contact's rise (tens of ms), fast beside the
#: torque sensors' non-linearity error drifting with the pose (2.5 % FS of the gravity torque, over seconds)
BIAS_TIME = 0.5


@dataclass
class ArmState:
    """One sample as the detectors see it; `valid` is False for a lost sample (then every value is stale)."""

    t: float = 0.0
    valid: bool = False
    settled: bool = False                                  # the filters have run their warm-up since a restart
    link_angles: Sequence[float] = ()                      # q̂ [rad]
    measured_torques: Sequence[float] = ()                 # τ_meas [N·m]
    gravity_torques: Sequence[float] = ()                  # τ_g(q̂) [N·m]
    external_torques: Sequence[float] = ()                 # τ_ext = τ_g(q̂) − τ_meas [N·m]
    residual: Sequence[float] = ()                         # τ_ext less its tracked bias [N·m]
    torque_rates: Sequence[float] = ()                     # dτ_meas/dt after the preset's filter [N·m/s]
    filtered_torques: Sequence[float] = ()                 # τ_meas after the preset's filter [N·m]
    filtered_angles: Sequence[float] = ()                  # q̂ after the same filter [rad]
    link_rates: Sequence[float] = ()                       # their backward difference [rad/s]
    restarts: int = 0                                      # estimator restarts so far (a detector's cue to reset)
    in_contact: bool = False                               # the caller's word: bias trackers hold still


class ArmEstimator:
    """Turns each sample of measured joint torques and motor angles into an ArmState. A lost sample (None) leaves
    the filters where they were; more than `bridge` lost in a row restart them (and the warm-up)."""

    def __init__(self, preset: Preset):
        self.model = preset.model
        self.kinematics = ArmKinematics(self.model)
        settings = preset.settings
        self.sample_time = settings.sample_time
        self.warmup, self.bridge = settings.warmup, settings.bridge
        self._coefficient = settings.filter_coefficient if settings.filter_stages else None
        self._stiffness = tuple(float(k) for k in self.model.K_J)
        self._bias_gain = 1.0 - math.exp(-self.sample_time / BIAS_TIME)
        self.state = ArmState()
        self._restart()

    def _restart(self) -> None:
        # one filter over the torques and the link angles side by side (one call a sample, not two)
        self._filter = ResidualFilter(2 * JOINTS, self._coefficient)
        self._filtered: Sequence[float] | None = None
        self._last_readings: tuple[list[float], list[float]] | None = None
        self._filtered_angles: Sequence[float] | None = None
        self.state.restarts += 1
        self._bias: list[float] | None = None
        self._samples = 0
        self._lost = 0

    def update(self, t: float, torques: Sequence[float] | None, angles: Sequence[float] | None,
               in_contact: bool = False, inertial: Sequence[float] | None = None) -> ArmState:
        """One sample; `in_contact` freezes the bias tracker (a contact is not a bias); `inertial` is the torque a
        planned acceleration takes, M(q_d) q̈_d (a move's ramps are no contact)."""
        state = self.state
        state.t = t
        if torques is None or angles is None or not all(map(math.isfinite, (*torques, *angles))):
            self._lost += 1
            if self._lost > self.bridge:
                self._restart()
            state.valid = False
            return state
        gap, self._lost = self._lost, 0
        state.in_contact = in_contact
        # plain floats: every sample, numpy on 4-vectors costs more than the arithmetic (the same IEEE operations)
        measured = [float(x) for x in torques]
        link_angles = [float(a) - x / k for a, x, k in zip(angles, measured, self._stiffness)]
        gravity = self.kinematics.gravity_floats(link_angles)
        external = [g - x for g, x in zip(gravity, measured)]
        if inertial is not None:
            external = [e + float(i) for e, i in zip(external, inertial)]
        bias = self._bias
        if bias is None:
            bias = self._bias = list(external)
        elif not in_contact:
            gain = self._bias_gain
            bias = self._bias = [b + gain * (e - b) for b, e in zip(bias, external)]
        if self._filtered is None:      # the filters start at the first sample, not at zero
            self._filter.start_at(measured + link_angles)
        elif gap:
            self._bridge_filters(gap, measured, link_angles)
        step = self.sample_time
        both = self._filter(measured + link_angles)
        filtered, angles = both[:JOINTS], both[JOINTS:]
        rates = [0.0] * JOINTS if self._filtered is None else \
            [(a - b) / step for a, b in zip(filtered, self._filtered)]
        self._filtered = filtered
        previous = angles if self._filtered_angles is None else self._filtered_angles
        state.link_rates = [(a - b) / step for a, b in zip(angles, previous)]
        state.filtered_torques, state.filtered_angles = filtered, angles
        self._filtered_angles = angles
        self._last_readings = (measured, link_angles)
        self._samples += 1
        state.valid, state.settled = True, self._samples > self.warmup
        state.link_angles, state.measured_torques, state.gravity_torques = link_angles, measured, gravity
        state.external_torques = external
        state.residual, state.torque_rates = [e - b for e, b in zip(external, bias)], rates
        return state

    def _bridge_filters(self, gap: int, measured: list[float], link_angles: list[float]) -> None:
        """Step the filters through the `gap` lost samples on the line between the readings either side: their
        rates then span one sample, not the gap (which, through the link damping, kicked the arm into a false
        contact after a 5 ms dropout)."""
        last_measured, last_angles = self._last_readings
        for k in range(1, gap + 1):
            share = k / (gap + 1)
            both = self._filter([a + share * (b - a) for a, b in zip(last_measured + last_angles,
                                                                     measured + link_angles)])
            self._filtered, self._filtered_angles = both[:JOINTS], both[JOINTS:]


@register_detector("torque", robots=("arm",))
class JointTorqueTest(Detector):
    """Paper 2's contact test, |τ_g(q̂) − τ_meas| against its tracked bias, on every joint at its own resolution: the
    largest |r_i| · LSB_4/LSB_i [N·m as joint 4 reads it], so the threshold is paper 2's ε4 and the coarser
    shoulder sensors (10.8 and 9.0 mN·m against 4.3) get proportionally more room."""

    unit = "N.m"

    def __init__(self, preset: Preset, threshold: float | None = None):
        super().__init__(preset, threshold)
        lsb = preset.model.torque_lsb
        self._scale = tuple(lsb[-1] / value for value in lsb)

    def _evaluate(self, state: ArmState) -> float:
        if not (state.valid and state.settled):
            return NAN
        return max(abs(r) * k for r, k in zip(state.residual, self._scale))


@register_detector("torque_rate", robots=("arm",))
class TorqueRate(Detector):
    """The largest joint's |dτ_meas/dt| after the preset's filter [N·m/s]: an impact shows as a steep rise
    whatever the object (paper 2, Fig. 7(f))."""

    unit = "N.m/s"

    def _evaluate(self, state: ArmState) -> float:
        if not (state.valid and state.settled):
            return NAN
        return max(abs(rate) for rate in state.torque_rates)


@register_detector("mo", robots=("arm",))
class FlexibleJointMomentumObserver(Detector):
    """The generalized-momentum observer on the link side (MODELS.md §6, flexible joints): p = M(q̂) q̂̇,
    r_n = K_O (p_n − p_0 − I_n), I_n = I_{n−1} + T_s (τ_J + Cᵀq̇ − g + r_{n−1}), so ṙ = K_O (τ_ext − r), on the
    filtered q̂ and τ_J; the output is the largest joint's |r| [N·m] after the preset's residual filter, against a
    bias tracked out of contact as the torque test's is (the torque sensors' non-linearity enters r as it does
    τ_ext)."""

    unit = "N.m"

    def __init__(self, preset: Preset, threshold: float | None = None):
        super().__init__(preset, threshold)
        self.kinematics = ArmKinematics(preset.model)
        settings = preset.settings
        self.gain, self.sample_time = settings.mo_gain, settings.sample_time
        self._smoothing = settings.mo_filter_coefficient
        self.residual = [0.0] * JOINTS
        self._restarts = -1
        self._bias_gain = 1.0 - math.exp(-self.sample_time / BIAS_TIME)

    def _reset(self, momentum: Sequence[float]) -> None:
        self._initial = list(momentum)
        self._integral = [0.0] * JOINTS
        self.residual = [0.0] * JOINTS
        self._filter = ResidualFilter(JOINTS, self._smoothing)
        self._bias: list[float] | None = None

    def _evaluate(self, state: ArmState) -> float:
        if not state.valid:
            return NAN
        momentum, coriolis, gravity = self.kinematics.momentum_terms(state.filtered_angles, state.link_rates)
        if state.restarts != self._restarts:
            self._restarts = state.restarts
            self._reset(momentum)
        step, gain = self.sample_time, self.gain
        self._integral = [i + step * (tau + c - g + r) for i, tau, c, g, r in
                          zip(self._integral, state.filtered_torques, coriolis, gravity, self.residual)]
        self.residual = [gain * (p - p0 - i) for p, p0, i in zip(momentum, self._initial, self._integral)]
        smoothed = self._filter(self.residual)
        if not state.settled:
            return NAN
        if self._bias is None:
            self._bias = list(smoothed)
        elif not state.in_contact:
            self._bias = [b + self._bias_gain * (r - b) for b, r in zip(self._bias, smoothed)]
        return max(abs(r - b) for r, b in zip(smoothed, self._bias))
