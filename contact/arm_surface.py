"""Surface following (paper 2 §4.3, Fig. 9): the forearm's end goes down onto a surface, presses it with a set
normal force and slides along it in a given direction, the normal learnt from the measured force. The follower
plans the links' path q_d; the arm controller's stiff PD follows it (docs/decisions/arm.md, D-arm-20)."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from contact.arm_model import FOREARM, ArmKinematics

#: a measured force this small beside the setpoint says nothing about the surface's normal
NORMAL_FROM_FORCE = 0.3
#: how close to the setpoint [fraction] the force must first come before the sliding starts
SLIDE_WHEN_WITHIN = 0.2
#: a goal direction whose part along the surface is shorter than this (of a unit vector) names no direction on
#: it: the follower presses in place rather than slide along the noise in n̂
MIN_TANGENT = 0.2
#: damping of the least-squares inverse of the 3 × 4 Jacobian [m], against a pose near a singularity (λ²/σ_min²
#: = 0.004 % of the speed lost where the Jacobian is weakest, σ_min ≈ 0.16 m)
DAMPING = 1e-3


@dataclass(frozen=True)
class SurfaceGoal:
    """The operator's goal: the normal force to keep [N], the speed along the surface [m/s], and the direction of
    motion in the base frame (the follower moves along its projection on the surface)."""

    force: float
    speed: float
    direction: tuple[float, float, float]

    def __post_init__(self):
        if not (math.isfinite(self.force) and self.force > 0.0):
            raise ValueError(f"SurfaceGoal: force = {self.force} N must be positive")
        if not (math.isfinite(self.speed) and self.speed >= 0.0):
            raise ValueError(f"SurfaceGoal: speed = {self.speed} m/s must not be negative")
        if not np.linalg.norm(self.direction) > 0.0:
            raise ValueError(f"SurfaceGoal: direction = {self.direction} must not be zero")


@dataclass(frozen=True)
class SurfaceSettings:
    """From [control]: the speed [m/s] at which the forearm's end goes down to find the surface, the time constant
    [s] of the normal force's loop on the arm's own compliance at the contact, and the farthest [m] the end may go
    along −n̂ looking for the surface (from the start, or from the touch once pressing: a table's edge)."""

    approach_speed: float
    force_time: float
    search_distance: float


class SurfaceFollower:
    """q_d(t) for one surface goal: "approach" along −n̂ (n̂ starts as up, against gravity) until the caller says
    the contact is there, then "press" the normal force toward its setpoint, then "slide" along the goal's
    direction projected on the surface while the force loop holds the setpoint. Once the end has gone
    `search_distance` along −n̂ without finding the surface, or beyond the touch without the force, it is
    "stopping" (its speed ramped down as smoothly as it ramps up) and then "lost" (q_d held). The
    contact point is the forearm's rounded end. The force loop moves the point along n̂ at (F_n − F_set)·gain, with the
    gain 1/(force_time·k_n) from k_n, the arm's stiffness at that point along n̂ (joint springs in series with the
    motor PD): a stiff object in series adds compliance and only slows the loop."""

    def __init__(self, kinematics: ArmKinematics, joint_stiffness: Sequence[float], gains: Sequence[float],
                 settings: SurfaceSettings, goal: SurfaceGoal, start: Sequence[float], sample_time: float,
                 max_acceleration: float):
        self.kinematics, self.settings, self.goal = kinematics, settings, goal
        self.sample_time = sample_time
        stiffness, gains = np.asarray(joint_stiffness, dtype=float), np.asarray(gains, dtype=float)
        self._joint_compliance = 1.0 / stiffness + np.where(gains > 0.0, 1.0 / np.maximum(gains, 1e-300), 0.0)
        gravity = np.asarray(kinematics.model.g, dtype=float)
        self.normal = -gravity / np.linalg.norm(gravity)
        self._direction = np.asarray(goal.direction, dtype=float) / np.linalg.norm(goal.direction)
        self.q = np.asarray(start, dtype=float)
        self.rate = np.zeros(len(self.q))
        self.acceleration = np.zeros(len(self.q))
        self.phase = "approach"
        self.normal_force = 0.0
        self.max_acceleration = max_acceleration
        self._phase_samples = 0
        self._ramp_time: float | None = None
        self._depth = 0.0           # m along −n̂ the end was steered, from the start (approach) or the touch
        self._end = (0.0, -kinematics.model.fore_length, 0.0)
        self.point = self.contact_point()

    def contact_point(self, q: Sequence[float] | None = None) -> np.ndarray:
        """The forearm's end where it meets the surface, in the forearm's frame: its rounded end (a cap of the link's
        radius h about the end of its axis, as the plant models a link meeting a half-space) at h along −n̂ from the
        axis end (at q_d by default; `point` holds it for the q_d of the last step)."""
        rotation, _ = self.kinematics.chain(self.q if q is None else q)[FOREARM]
        facing = np.reshape(rotation, (3, 3)).T @ (-self.normal)
        return np.asarray(self._end) + self.kinematics.model.link_radius * facing

    def step(self, force: Sequence[float] | None, touching: bool) -> tuple[np.ndarray, np.ndarray]:
        """One sample: the force on the arm at the contact point in the base frame [N] (None: no estimate this
        sample) and whether the contact is detected. Returns (q_d, q̇_d)."""
        goal = self.goal
        if self.phase == "lost":
            self.rate, self.acceleration = np.zeros(len(self.q)), np.zeros(len(self.q))
            return self.q, self.rate
        if force is not None:
            self._learn(np.asarray(force, dtype=float))
        if self.phase == "approach" and touching:
            self._enter("press")
        if self.phase == "press" and abs(self.normal_force - goal.force) <= SLIDE_WHEN_WITHIN * goal.force:
            self._enter("slide")
        self._phase_samples += 1
        # the point that faces the surface rolls round the end's cap as the link turns, h from its centre along
        # −n̂: it moves as the centre does, so that is the point to steer
        jacobian = self.kinematics.point_jacobian(self.q, FOREARM, self._end)
        point_velocity = self._point_velocity(jacobian)
        self._depth -= float(point_velocity @ self.normal) * self.sample_time
        if self._depth > self.settings.search_distance and self.phase != "stopping":
            self._stop_velocity = point_velocity
            self._enter("stopping")
            point_velocity = self._point_velocity(jacobian)
        rate = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + DAMPING**2 * np.eye(3), point_velocity)
        self.acceleration = (rate - self.rate) / self.sample_time
        self.rate = rate
        self.q = self.q + self.sample_time * self.rate
        self.point = self.contact_point()
        return self.q, self.rate

    def retarget(self, goal: SurfaceGoal) -> None:
        """A new goal while following: its force, speed and direction, with the surface learnt so far (a slide
        ramps to its new speed)."""
        self.goal = goal
        self._direction = np.asarray(goal.direction, dtype=float) / np.linalg.norm(goal.direction)
        if self.phase == "slide":
            self._enter("press")

    def _enter(self, phase: str) -> None:
        if phase == "press" and self.phase == "approach":
            self._depth = 0.0
        self.phase, self._phase_samples, self._ramp_time = phase, 0, None

    def _ramp(self, jacobian: np.ndarray, speed: float) -> float:
        """The share of a phase's speed reached so far: ½(1 − cos(π t/t_b)), t_b long enough that the links'
        acceleration, at most (π/2)·speed/(t_b·σ_min(J)), stays under max_acceleration (a step in speed would kick
        the joint springs, and the torque test would take the kick for the contact)."""
        if self._ramp_time is None:                  # once per phase, at its start
            smallest = float(np.linalg.svd(jacobian, compute_uv=False)[-1])
            self._ramp_time = 0.5 * math.pi * speed / (self.max_acceleration * max(smallest, DAMPING))
        ramp = self._ramp_time
        elapsed = self._phase_samples * self.sample_time
        return 1.0 if elapsed >= ramp else 0.5 * (1.0 - math.cos(math.pi * elapsed / ramp))

    def _learn(self, force: np.ndarray) -> None:
        """The normal force F·n̂, and n̂ itself from the force's part across the sliding direction (friction acts
        along it), once the force is large enough to tell."""
        self.normal_force = float(force @ self.normal)
        across = force - (force @ self._tangent()) * self._tangent()
        size = np.linalg.norm(across)
        if self.phase != "approach" and size > NORMAL_FROM_FORCE * self.goal.force:
            smoothing = min(1.0, self.sample_time / self.settings.force_time)
            normal = self.normal + smoothing * (across / size - self.normal)
            self.normal = normal / np.linalg.norm(normal)

    def _tangent(self) -> np.ndarray:
        along = self._direction - (self._direction @ self.normal) * self.normal
        length = np.linalg.norm(along)
        return along / length if length >= MIN_TANGENT else np.zeros(3)

    def _point_velocity(self, jacobian: np.ndarray) -> np.ndarray:
        if self.phase == "stopping":                 # the ramp down to rest, as smooth as the ramps up
            speed = float(np.linalg.norm(self._stop_velocity))
            share = self._ramp(jacobian, speed)
            if share >= 1.0:
                self._enter("lost")
            return (1.0 - share) * self._stop_velocity
        if self.phase == "approach":
            speed = self.settings.approach_speed
            return -speed * self._ramp(jacobian, speed) * self.normal
        compliance = float(self.normal @ (jacobian * self._joint_compliance) @ jacobian.T @ self.normal)
        gain = compliance / self.settings.force_time            # m/(N·s): 1/(τ_f·k_n)
        # no faster along the normal than the approach: a wild force estimate must not throw the arm
        limit = self.settings.approach_speed
        velocity = -min(max(gain * (self.goal.force - self.normal_force), -limit), limit) * self.normal
        if self.phase == "slide":
            velocity = velocity + self.goal.speed * self._ramp(jacobian, self.goal.speed) * self._tangent()
        return velocity
