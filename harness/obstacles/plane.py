"""A fixed wall: the half-space normal.x < offset is solid."""
from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from harness.obstacles.base import ObstacleModel, register_obstacle
from harness.plan.fields import ContactSurface, Vector3, unit_vector


class PlaneObstacle(ContactSurface):
    """A fixed wall: the half-space normal.x < offset is solid."""

    kind: Literal["plane"]
    normal: Vector3 = Field(description="unit normal into free space")
    offset: float = Field(description="the wall is at normal.x = offset [m]")

    @field_validator("normal")
    @classmethod
    def _unit(cls, value: list[float]) -> list[float]:
        return unit_vector(value, "normal")


@register_obstacle("plane")
class Wall(ObstacleModel):
    Spec = PlaneObstacle

    def half_spaces(self, t_s, reaction):
        return [(tuple(self.spec.normal), self.spec.offset, (0.0, 0.0, 0.0))]
