"""The obstacle-kind base class and registry, and the shapes the plant's slots take (docs/fmu-interface.md)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Sequence

from pydantic import BaseModel

from harness.registry import registrar

Vector = tuple[float, float, float]
HalfSpace = tuple[Vector, float, Vector]            # (unit normal into free space, offset, velocity)
Sphere = tuple[Vector, float, Vector]               # (centre, radius, centre velocity)

OBSTACLE_KINDS: dict[str, type["ObstacleModel"]] = {}
register_obstacle = registrar(OBSTACLE_KINDS)


@dataclass(frozen=True)
class SlotNeeds:
    half_spaces: int = 0
    spheres: int = 0

    def __add__(self, other: "SlotNeeds") -> "SlotNeeds":
        return SlotNeeds(self.half_spaces + other.half_spaces, self.spheres + other.spheres)


@dataclass
class Reaction:
    """The plant's truth the environment reacts to, read after each step: each site's reference point and each
    slot's normal force."""

    site_refs: list[Vector] = field(default_factory=list)
    half_space_forces: list[float] = field(default_factory=list)
    sphere_forces: list[float] = field(default_factory=list)


class PiecewiseLinear:
    """A path [[t, value...], ...]: the values before its first time, linear between its points, the last values
    after its end; the rate is the segment's slope (0 outside the path)."""

    def __init__(self, path: Sequence[Sequence[float]]):
        self._times = [float(point[0]) for point in path]
        self._values = [tuple(float(v) for v in point[1:]) for point in path]

    def at(self, t_s: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        times, values = self._times, self._values
        still = tuple(0.0 for _ in values[0])
        if t_s <= times[0]:
            return values[0], still
        for k in range(1, len(times)):
            if t_s < times[k]:
                span = times[k] - times[k - 1]
                rate = tuple((b - a) / span for a, b in zip(values[k - 1], values[k]))
                return tuple(a + r * (t_s - times[k - 1]) for a, r in zip(values[k - 1], rate)), rate
        return values[-1], still


def dot(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Sequence[float], b: Sequence[float]) -> Vector:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.sqrt(sum((a[i] - b[i]) ** 2 for i in range(3)))


class ObstacleModel:
    """One plan obstacle: the slots it occupies, refilled before every step. A subclass sets `Spec` (its pydantic
    schema, with a `kind` literal) and overrides what it uses."""

    kind: ClassVar[str]
    Spec: ClassVar[type[BaseModel]]

    def __init__(self, spec, step_s: float):
        self.spec = spec
        self.step_s = step_s
        self.stiffness, self.damping, self.stiffening = spec.stiffness, spec.damping, spec.stiffening
        self.first_half_space = 0             # its slots, assigned by the environment
        self.first_sphere = 0

    @property
    def surface(self) -> tuple[float, float, float]:
        """Its slots' surface inputs, in the FMU's order: stiffness, damping, stiffening."""
        return self.stiffness, self.damping, self.stiffening

    @classmethod
    def needs(cls, spec) -> SlotNeeds:
        return SlotNeeds(half_spaces=1)

    def half_spaces(self, t_s: float, reaction: Reaction) -> list[HalfSpace]:
        return []

    def spheres(self, t_s: float, reaction: Reaction) -> list[Sphere]:
        return []

    def surface_distance(self, point: Sequence[float]) -> float:
        """Distance of a point to the obstacle's surface as the plan placed it (t = 0), for map scoring."""
        surfaces = [abs(dot(n, point) - d) for n, d, _ in self.half_spaces(0.0, Reaction())]
        surfaces += [abs(distance(point, c) - r) for c, r, _ in self.spheres(0.0, Reaction())]
        return min(surfaces) if surfaces else math.inf
