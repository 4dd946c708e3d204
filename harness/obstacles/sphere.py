"""A sphere, fixed, moving at a constant velocity, or following a path: sphere-point Hunt-Crossley contact inside
the plant."""
from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from harness.obstacles.base import ObstacleModel, PiecewiseLinear, SlotNeeds, register_obstacle
from harness.plan.fields import ContactSurface, Vector3, path_times


class SphereObstacle(ContactSurface):
    """A solid sphere: its centre at `center`, moving with `velocity` from t = 0 (default at rest), or along `path`
    (an object pressed into the robot and taken away)."""

    kind: Literal["sphere"]
    center: Vector3 | None = Field(None, description="centre at t = 0, base frame [m] (or give path)")
    radius: float = Field(gt=0.0, description="[m]")
    velocity: Vector3 | None = Field(None, description="centre velocity [m/s] (default at rest)")
    path: list[Annotated[list[float], Field(min_length=4, max_length=4)]] | None = Field(
        None, min_length=2, description="[[t, x, y, z], ...]: the centre's positions [s, m], linear between "
                                        "(instead of center and velocity)")

    @field_validator("path")
    @classmethod
    def _increasing(cls, value: list[list[float]] | None) -> list[list[float]] | None:
        return None if value is None else path_times(value)

    @model_validator(mode="after")
    def _placed_once(self) -> "SphereObstacle":
        if self.path is None and self.center is None:
            raise ValueError("give center (and velocity) or path")
        if self.path is not None and (self.center is not None or self.velocity is not None):
            raise ValueError("give path or center and velocity, not both")
        return self


@register_obstacle("sphere")
class Ball(ObstacleModel):
    Spec = SphereObstacle

    def __init__(self, spec: SphereObstacle, step_s: float):
        super().__init__(spec, step_s)
        self._path = PiecewiseLinear(spec.path) if spec.path is not None else None
        self._velocity = tuple(spec.velocity or (0.0, 0.0, 0.0))

    @classmethod
    def needs(cls, spec: SphereObstacle) -> SlotNeeds:
        return SlotNeeds(spheres=1)

    def spheres(self, t_s, reaction):
        spec = self.spec
        if self._path is not None:
            centre, velocity = self._path.at(t_s)
            return [(centre, spec.radius, velocity)]
        centre = tuple(spec.center[i] + self._velocity[i] * t_s for i in range(3))
        return [(centre, spec.radius, self._velocity)]
