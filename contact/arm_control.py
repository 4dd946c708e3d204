"""The arm node's controller (MODELS.md §4c, paper 2 §4.3): the goal in link angles, the motor PD with gravity
compensation that follows it in free motion, and on contact the admittance of eq. (14) per joint with the set
the object's class picks (softer for a dangerous object)."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from contact.arm_model import JOINTS, ArmKinematics, ArmModel
from contact.arm_surface import SurfaceFollower, SurfaceGoal, SurfaceSettings


@dataclass(frozen=True)
class ArmControl:
    """The arm node's controller (contact/presets/arm.toml [control]): the motor PD with gravity compensation of
    MODELS.md §4c, the link damping it adds through the motors, and paper 2's admittance sets (J_d, D_d, K_d) per
    joint for safe and hard objects (eq. 14)."""

    stiffness: tuple[float, float, float, float]        # K_P [N·m/rad]
    damping: tuple[float, float, float, float]          # K_D [N·m·s/rad]
    link_damping: tuple[float, float, float, float]     # [N·m·s/rad] on the link rate q̂̇: the joint springs ring
    safe_admittance: tuple[float, float, float]         # (J_d [kg·m²], D_d [N·m·s/rad], K_d [N·m/rad])
    hard_admittance: tuple[float, float, float]         # "soften" for a dangerous object
    max_speed: float                                    # rad/s, the fastest move_to a goal of duration 0 gets
    max_acceleration: float                             # rad/s², how fast a move gets up to its speed
    surface_approach_speed: float                       # m/s, the forearm's end going down onto a surface
    surface_force_time: float                           # s, the time constant of the surface's normal-force loop
    surface_search_distance: float                      # m, the farthest the end goes along −n̂ for a surface


class JointGoal:
    """Where the links should be, q_d(t) and q̇_d(t): held, moved to along a trapezoidal speed profile (constant
    joint speed between smooth ramps of `max_acceleration` on average, so a move does not kick the torque test), or
    streamed."""

    def __init__(self, start: Sequence[float], max_speed: float, max_acceleration: float):
        self.kind = "hold"
        self.max_speed, self.max_acceleration = max_speed, max_acceleration
        self._from = self._to = np.asarray(start, dtype=float)
        self._start_time, self._duration, self._ramp = 0.0, 0.0, 0.0

    def hold(self, q: Sequence[float], t: float) -> None:
        self.kind = "hold"
        self._from = self._to = np.asarray(q, dtype=float)
        self._duration = 0.0

    def move_to(self, q: Sequence[float], duration: float, t: float) -> None:
        """From where the goal is now to q in `duration` s (0, or too short: as fast as the limits allow)."""
        here, _ = self.at(t)
        target = np.asarray(q, dtype=float)
        distance = float(np.max(np.abs(target - here)))
        self.kind = "move_to"
        self._from, self._to, self._start_time = here, target, t
        speed, acceleration = self.max_speed, self.max_acceleration
        # the quickest trapezoid, or a triangle for a move too short to reach the top speed
        fastest = distance / speed + speed / acceleration if distance >= speed ** 2 / acceleration \
            else 2.0 * math.sqrt(distance / acceleration)
        self._duration = max(duration, fastest)
        # the ramp time t_b of a trapezoid covering the distance in the duration: a t_b (T − t_b) = distance
        discriminant = max(self._duration ** 2 - 4.0 * distance / self.max_acceleration, 0.0)
        self._ramp = 0.5 * (self._duration - math.sqrt(discriminant))

    def trajectory_point(self, q: Sequence[float], t: float, period: float) -> None:
        """A streamed setpoint: reached by the next one, `period` s later, at constant speed."""
        here, _ = self.at(t)
        self.kind = "trajectory"
        self._from, self._to, self._start_time = here, np.asarray(q, dtype=float), t
        self._duration, self._ramp = period, 0.0

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        elapsed = t - self._start_time
        if self._duration <= 0.0 or elapsed >= self._duration:
            return self._to, np.zeros(JOINTS)
        fraction, speed = self._profile(max(elapsed, 0.0))
        span = self._to - self._from
        return self._from + fraction * span, speed * span

    def acceleration(self, t: float) -> np.ndarray:
        """q̈_d(t): nonzero only in a move's ramps (the inertial torques the torque test must not take for a
        contact)."""
        elapsed, ramp = t - self._start_time, self._ramp
        if self._duration <= 0.0 or ramp <= 0.0 or not 0.0 <= elapsed < self._duration:
            return np.zeros(JOINTS)
        cruise = 1.0 / (self._duration - ramp)
        if elapsed < ramp:
            rate = 0.5 * cruise * math.pi / ramp * math.sin(math.pi * elapsed / ramp)
        elif elapsed > self._duration - ramp:
            rate = -0.5 * cruise * math.pi / ramp * math.sin(math.pi * (self._duration - elapsed) / ramp)
        else:
            return np.zeros(JOINTS)
        return rate * (self._to - self._from)

    def _profile(self, elapsed: float) -> tuple[float, float]:
        """The fraction of the way covered, and its rate, at `elapsed` s into the move."""
        total, ramp = self._duration, self._ramp
        if ramp <= 0.0:
            return elapsed / total, 1.0 / total
        cruise = 1.0 / (total - ramp)                   # the fraction's rate between the ramps
        if elapsed < ramp:
            return self._ramp_part(elapsed, cruise)
        if elapsed <= total - ramp:
            return cruise * (elapsed - 0.5 * ramp), cruise
        covered, rate = self._ramp_part(total - elapsed, cruise)
        return 1.0 - covered, rate

    def _ramp_part(self, elapsed: float, cruise: float) -> tuple[float, float]:
        """A ramp's speed rises as ½(1 − cos(π t/t_b)): its acceleration starts and ends at zero, so the move
        does not ring the joint springs (their ≈ 10 Hz mode is barely damped), and it covers what a linear ramp
        does, cruise·t_b/2."""
        ramp = self._ramp
        phase = math.pi * elapsed / ramp
        return 0.5 * cruise * (elapsed - ramp / math.pi * math.sin(phase)), 0.5 * cruise * (1.0 - math.cos(phase))

    def reached(self, t: float) -> bool:
        """Whether the goal's motion is over at t (a hold always is)."""
        return self.kind == "hold" or self._duration <= 0.0 or t - self._start_time >= self._duration


class Admittance:
    """J_d Δθ̈ + D_d Δθ̇ + K_d Δθ = τ_ext per joint (paper 2 eq. 14), semi-implicit Euler at the sample time:
    with MODELS.md §4c's sign (τ_ext = J_cᵀF, the torque the environment applies) the arm yields to a push."""

    def __init__(self, parameters: tuple[float, float, float], sample_time: float):
        self.inertia, self.damping, self.stiffness = parameters
        self.sample_time = sample_time
        self.offset = [0.0] * JOINTS            # Δθ [rad]
        self.rate = [0.0] * JOINTS              # Δθ̇ [rad/s]

    def step(self, external_torque: Sequence[float]) -> list[float]:
        inertia, damping, stiffness, step = self.inertia, self.damping, self.stiffness, self.sample_time
        acceleration = [(float(tau) - damping * r - stiffness * o) / inertia
                        for tau, r, o in zip(external_torque, self.rate, self.offset)]
        self.rate = [r + step * a for r, a in zip(self.rate, acceleration)]
        self.offset = [o + step * r for o, r in zip(self.offset, self.rate)]
        return self.offset


class ArmController:
    """τ_m = g(q_d) + K_P (θ_c − θ) + K_D (θ̇_c − θ̇) − D_link q̂̇_err with θ_c = q_d + g(q_d)/K_J (+ Δθ in
    admittance): the motor target that leaves the link at q_d under gravity (MODELS.md §4c)."""

    def __init__(self, model: ArmModel, control: ArmControl, sample_time: float, start: Sequence[float]):
        self.kinematics = ArmKinematics(model)
        self.control, self.sample_time = control, sample_time
        self._stiffness, self._gains = tuple(map(float, model.K_J)), tuple(map(float, control.stiffness))
        self._damping, self._link_damping = tuple(map(float, control.damping)), tuple(map(float, control.link_damping))
        self.goal = JointGoal(start, control.max_speed, control.max_acceleration)
        self.admittance: Admittance | None = None
        self.surface: SurfaceFollower | None = None
        self._frozen: np.ndarray | None = None

    def contact(self, t: float) -> None:
        """The estimate is in: the goal stops where it is, and holds there (a move must not go on underneath, to
        be stepped to by the next goal)."""
        if self._frozen is None:
            self._frozen, _ = self.goal.at(t)
            self.goal.hold(self._frozen, t)

    def comply(self, dangerous: bool | None) -> None:
        """The object is known (or not, None: treated as dangerous): yield with the admittance set of its class."""
        parameters = self.control.safe_admittance if dangerous is False else self.control.hard_admittance
        self.admittance = Admittance(parameters, self.sample_time)

    def free(self, t: float) -> None:
        """A new goal: back to free motion from where the links are meant to be now: the surface follower's path,
        or the stopped goal plus the admittance's yield."""
        if self.surface is not None:
            self.goal.hold(self.surface.q, t)
        elif self._frozen is not None:
            offset = self.admittance.offset if self.admittance is not None else [0.0] * JOINTS
            self.goal.hold([q + o for q, o in zip(self._frozen, offset)], t)
        self._frozen, self.admittance, self.surface = None, None, None

    def follow(self, goal: SurfaceGoal, t: float) -> SurfaceFollower:
        """Follow a surface from where the links are meant to be now; a follower already running takes the new goal
        and keeps what it learnt of the surface."""
        if self.surface is not None and self.surface.phase != "lost":
            self.surface.retarget(goal)
            return self.surface
        self.free(t)
        start, _ = self.goal.at(t)
        settings = SurfaceSettings(self.control.surface_approach_speed, self.control.surface_force_time,
                                   self.control.surface_search_distance)
        self.surface = SurfaceFollower(self.kinematics, self._stiffness, self._gains, settings, goal, start,
                                       self.sample_time, self.control.max_acceleration)
        return self.surface

    def command(self, t: float, motor_angles: Sequence[float], motor_rates: Sequence[float],
                link_rates: Sequence[float], external_torque: Sequence[float]) -> list[float]:
        if self.surface is not None:
            target, rate = self.surface.q, self.surface.rate
        elif self._frozen is not None:
            target, rate = self._frozen, np.zeros(JOINTS)
        else:
            target, rate = self.goal.at(t)
        gravity = self.kinematics.gravity_floats(target)
        # plain floats: numpy on 4-vectors costs more than the arithmetic (the same IEEE operations)
        motor_target = [q + g / k for q, g, k in zip(target, gravity, self._stiffness)]
        rate = [float(r) for r in rate]
        if self.admittance is not None:
            offset = self.admittance.step(external_torque)
            motor_target = [m + o for m, o in zip(motor_target, offset)]
            rate = [r + a for r, a in zip(rate, self.admittance.rate)]
        torque = [g + kp * (m - a) + kd * (r - ar) for g, kp, m, a, kd, r, ar in
                  zip(gravity, self._gains, motor_target, motor_angles, self._damping, rate, motor_rates)]
        if self._frozen is None and self.surface is None:
            # free motion only: against an object the filtered (late) link rate would feed a limit cycle
            torque = [x + d * (r - lr) for x, d, r, lr in zip(torque, self._link_damping, rate, link_rates)]
        return torque
