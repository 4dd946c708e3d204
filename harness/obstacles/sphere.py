"""A sphere, fixed or moving at a constant velocity: sphere-point Hunt-Crossley contact inside the plant."""
from __future__ import annotations

from typing import Literal

from pydantic import Field

from harness.obstacles.base import ObstacleModel, SlotNeeds, register_obstacle
from harness.plan.fields import ContactSurface, Vector3


class SphereObstacle(ContactSurface):
    """A solid sphere; its centre moves with `velocity` from t = 0 (default at rest)."""

    kind: Literal["sphere"]
    center: Vector3 = Field(description="centre at t = 0, base frame [m]")
    radius: float = Field(gt=0.0, description="[m]")
    velocity: Vector3 = Field(default_factory=lambda: [0.0, 0.0, 0.0], description="centre velocity [m/s]")


@register_obstacle("sphere")
class Ball(ObstacleModel):
    Spec = SphereObstacle

    @classmethod
    def needs(cls, spec: SphereObstacle) -> SlotNeeds:
        return SlotNeeds(spheres=1)

    def spheres(self, t_s, reaction):
        spec = self.spec
        centre = tuple(spec.center[i] + spec.velocity[i] * t_s for i in range(3))
        return [(centre, spec.radius, tuple(spec.velocity))]
