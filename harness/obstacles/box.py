"""The robot inside a box: one inward-facing wall per face except the open ones."""
from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from harness.obstacles.base import HalfSpace, ObstacleModel, SlotNeeds, register_obstacle
from harness.plan.fields import ContactSurface, Vector3

FACES = ("+x", "-x", "+y", "-y", "+z", "-z")


class BoxObstacle(ContactSurface):
    """The robot inside a box: one inward-facing wall per face except the open ones."""

    kind: Literal["box"]
    center: Vector3 = Field(description="box centre, base frame [m]")
    size: Vector3 = Field(description="inner edge lengths along x, y, z [m]")
    open: list[Literal[FACES]] = Field(default_factory=lambda: ["-z"],  # type: ignore[valid-type]
                                       description="faces without a wall (default -z: the robot enters there)")

    @field_validator("size")
    @classmethod
    def _positive(cls, value: list[float]) -> list[float]:
        if min(value) <= 0:
            raise ValueError("size must be positive along every axis")
        return value


@register_obstacle("box")
class Box(ObstacleModel):
    Spec = BoxObstacle

    def __init__(self, spec: BoxObstacle, step_s: float):
        super().__init__(spec, step_s)
        self._walls: list[HalfSpace] = []
        for axis in range(3):
            for sign, face in ((1, "+"), (-1, "-")):
                if f"{face}{'xyz'[axis]}" in spec.open:
                    continue
                wall_at = spec.center[axis] + sign * spec.size[axis] / 2
                normal = [0.0, 0.0, 0.0]
                normal[axis] = -float(sign)  # into the box
                self._walls.append((tuple(normal), -sign * wall_at, (0.0, 0.0, 0.0)))

    @classmethod
    def needs(cls, spec: BoxObstacle) -> SlotNeeds:
        return SlotNeeds(half_spaces=6 - len(set(spec.open)))

    def half_spaces(self, t_s, reaction):
        return self._walls
