"""Goal tracking for a continuum robot of one or more sections: the operator's goals (hold, move_to,
circumnutation, trajectory, tap) become a bend setpoint θ_d(t) for every section (θx, θy per section, base to tip)
and, for extensible sections, their lengths; the robot's actuation (contact.robots) turns it into commands. The
Tendril's inverse statics (motor reel-ins or tensions) is here. Circumnutation and tapping move the distal
section: in tap mode a detected contact makes it back off and tap again (paper 1 §III-B); every contact location
goes into the obstacle map."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from contact.kinematics import COS_ALPHA, SIN_ALPHA

Vector2 = tuple[float, float]
TENDON_DIRECTIONS = tuple(zip(COS_ALPHA, SIN_ALPHA))   # u_i = (cos α_i, sin α_i)


@dataclass(frozen=True)
class SectionModel:
    """The DUT's nominal model of the section (from its preset, never from the plant)."""

    s: float
    R: float
    EI: float
    k_t: float
    T0: float
    mass: float
    gravity: tuple[float, float, float]

    @property
    def bending_stiffness(self) -> float:
        return self.EI / self.s


MIN_TENSION = 2.0   # N: every tendon stays this taut (a slack tendon holds nothing)


class InverseStatics:
    """Motor reel-ins (or tensions) that hold a bend θ against the bending stiffness and gravity on the tip mass:
    R k_t Σ u_i u_mot,i = (K_b + 1.5 k_t R²) θ − J_θᵀ m g, minimum-norm (Σ u_i u_iᵀ = 1.5 I), plus the common
    reel-in that keeps every tendon at least MIN_TENSION taut (Σ u_i = 0: it adds no moment)."""

    def __init__(self, model: SectionModel, gravity_moment: Callable[[float, float], Vector2]):
        self.model = model
        self.gravity_moment = gravity_moment   # J_θ(θ)ᵀ m g: the moment gravity puts on the bend [N m]

    def elastic_moment(self, theta: Vector2) -> Vector2:
        """The bending moment the tendons must supply: K_b θ − J_θᵀ m g [N m]."""
        k_b = self.model.bending_stiffness
        gx, gy = self.gravity_moment(*theta)
        return k_b * theta[0] - gx, k_b * theta[1] - gy

    def motor_positions(self, theta: Vector2) -> tuple[float, float, float]:
        m = self.model
        tx, ty = theta
        ex, ey = self.elastic_moment(theta)
        stiffening = 1.5 * m.k_t * m.R * m.R
        mx, my = ex + stiffening * tx, ey + stiffening * ty
        scale = 2.0 / (3.0 * m.k_t * m.R)
        reel = [scale * (ux * mx + uy * my) for ux, uy in TENDON_DIRECTIONS]
        # the slackest tendon's tension T0 + k_t (u_i − R u_iᵀθ) decides the common reel-in
        slackest = min(u - m.R * (ux * tx + uy * ty) for u, (ux, uy) in zip(reel, TENDON_DIRECTIONS))
        common = max(0.0, (MIN_TENSION - m.T0) / m.k_t - slackest)
        return reel[0] + common, reel[1] + common, reel[2] + common

    def tensions(self, theta: Vector2) -> tuple[float, float, float]:
        """Minimum-norm model tensions T0 + (2/(3R)) u_iᵀ(K_b θ − J_θᵀ m g) (MODELS.md §3), raised in common so
        none is below MIN_TENSION."""
        ex, ey = self.elastic_moment(theta)
        scale = 2.0 / (3.0 * self.model.R)
        tension = [self.model.T0 + scale * (ux * ex + uy * ey) for ux, uy in TENDON_DIRECTIONS]
        common = max(0.0, MIN_TENSION - min(tension))
        return tuple(t + common for t in tension)  # type: ignore[return-value]


Bends = tuple[float, ...]      # (θx, θy) per section, base to tip


@dataclass
class TapState:
    depth: float
    period: float
    remaining: int | None          # None: until the run ends
    contact_theta: Bends | None = None
    started_at: float = 0.0


@dataclass
class Goal:
    kind: str = "idle"
    theta: Bends = (0.0, 0.0)
    start_theta: Bends = (0.0, 0.0)
    start_time: float = 0.0
    duration: float = 0.0
    bend: float = 0.0
    period: float = 1.0
    clockwise: bool = False
    lengths: tuple[float, ...] | None = None   # extensible sections' lengths (None: the actuation's choice)
    start_lengths: tuple[float, ...] | None = None


RAMP_PERIODS = 0.5     # circumnutation grows its bend over this many periods (no step at the start)


class GoalTracker:
    """θ_d(t) from the current goal for `sections` sections; tap mode overlays back-off-and-return cycles of the
    distal section after each contact. `lengths` are the current goal's section lengths."""

    def __init__(self, sections: int = 1, lengths: tuple[float, ...] | None = None) -> None:
        rest = (0.0,) * (2 * sections)
        self.goal = Goal(theta=rest, start_theta=rest, lengths=lengths)
        self.tap: TapState | None = None
        self.enabled = True
        self.setpoint: Bends = rest
        self.lengths: tuple[float, ...] | None = lengths   # the section lengths of the setpoint
        self.paused = 0.0            # time the base motion stood still while tapping [s]
        self._last_update: float | None = None

    def hold(self, theta: Bends, now: float, lengths: tuple[float, ...] | None = None) -> None:
        self.goal = Goal("hold", tuple(theta), self.setpoint, now, lengths=lengths or self.lengths)

    def move_to(self, theta: Bends, duration: float, now: float, lengths: tuple[float, ...] | None = None) -> None:
        """Bends and lengths move together, by the same smoothstep."""
        self.goal = Goal("move_to", tuple(theta), self.setpoint, now, duration, lengths=lengths or self.lengths,
                         start_lengths=self.lengths)

    def circumnutate(self, bend: float, period: float, clockwise: bool, now: float) -> None:
        """The distal section circles; the sections below hold where the setpoint has them."""
        self.paused = 0.0
        self.goal = Goal("circumnutation", self.setpoint, self.setpoint, now, bend=bend, period=period,
                         clockwise=clockwise, lengths=self.lengths)

    def trajectory_point(self, theta: Bends, now: float) -> None:
        self.goal = Goal("trajectory", tuple(theta), tuple(theta), now, lengths=self.lengths)

    def start_tapping(self, depth: float, period: float, count: int) -> None:
        self.tap = TapState(depth, period, count or None)

    def stop_tapping(self) -> None:
        self.tap = None

    def on_contact(self, theta: Bends, now: float) -> None:
        """A detected contact at bend θ: in tap mode, start a back-off-and-return cycle from there."""
        if self.tap is not None and (self.tap.remaining is None or self.tap.remaining > 0):
            if self.tap.contact_theta is None:
                self.tap.contact_theta = theta
                self.tap.started_at = now
                if self.tap.remaining is not None:
                    self.tap.remaining -= 1

    def update(self, now: float) -> Bends:
        tapping = self.tap is not None and self.tap.contact_theta is not None
        if tapping and self._last_update is not None:
            self.paused += now - self._last_update
        self._last_update = now
        base = self._base(now)
        self.setpoint = self._tapping(base, now) if self.tap is not None else base
        self.lengths = self._lengths(now)
        return self.setpoint

    def _lengths(self, now: float) -> tuple[float, ...] | None:
        goal = self.goal
        if goal.kind == "move_to" and goal.duration > 0 and goal.lengths and goal.start_lengths:
            a = min(1.0, (now - goal.start_time) / goal.duration)
            a = a * a * (3.0 - 2.0 * a)
            return tuple(start + a * (end - start) for start, end in zip(goal.start_lengths, goal.lengths))
        return goal.lengths

    def _base(self, now: float) -> Bends:
        goal = self.goal
        if goal.kind == "move_to" and goal.duration > 0:
            a = min(1.0, (now - goal.start_time) / goal.duration)
            a = a * a * (3.0 - 2.0 * a)  # smoothstep: no velocity jump at either end
            return tuple(start + a * (end - start) for start, end in zip(goal.start_theta, goal.theta))
        if goal.kind == "circumnutation":
            elapsed = now - goal.start_time - self.paused
            bend = goal.bend * min(1.0, elapsed / (RAMP_PERIODS * goal.period))
            phase = 2.0 * math.pi * elapsed / goal.period * (-1.0 if goal.clockwise else 1.0)
            return (*goal.theta[:-2], bend * math.cos(phase), bend * math.sin(phase))
        return goal.theta

    def _tapping(self, base: Bends, now: float) -> Bends:
        """Back off from the contact bend by `depth` (towards the straight pose) and return, over one tap period;
        the base motion waits meanwhile, so the next approach touches the same spot again."""
        tap = self.tap
        if tap.contact_theta is None:
            return base
        elapsed = now - tap.started_at
        if elapsed >= tap.period:
            tap.contact_theta = None
            return base
        *below, cx, cy = tap.contact_theta
        norm = math.hypot(cx, cy)
        back = tap.depth * math.sin(math.pi * elapsed / tap.period)
        if norm < 1e-9:
            return (*below, cx, cy)
        return (*below, cx - back * cx / norm, cy - back * cy / norm)


@dataclass
class ObstacleMap:
    """Contact locations (tip positions at detection), merged when closer than `merge_distance`."""

    merge_distance: float = 0.01
    limit: int = 255
    entries: list[tuple[float, float, float]] = field(default_factory=list)
    pending: list[int] = field(default_factory=list)

    def add(self, point: tuple[float, float, float]) -> int | None:
        for index, existing in enumerate(self.entries):
            if math.dist(existing, point) < self.merge_distance:
                return None
        if len(self.entries) >= self.limit:
            return None
        self.entries.append(point)
        self.pending.append(len(self.entries) - 1)
        return len(self.entries) - 1
