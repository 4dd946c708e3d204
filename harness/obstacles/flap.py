"""A hinged flap (paper 1's taped box lid): shut until the normal force on it exceeds `hold_force`, then a damped
rotor about its hinge, pushed by the contact and pulled back towards `rest_angle` by its spring, so it can swing
back and strike the robot. Its angle is integrated here (semi-implicit Euler, one step) from the plant's truth of
the last step."""
from __future__ import annotations

import math
from typing import Literal, Sequence

from pydantic import Field, field_validator

from harness.obstacles.base import ObstacleModel, Reaction, Vector, cross, dot, register_obstacle
from harness.plan.fields import ContactSurface, Vector3, unit_vector


class FlapObstacle(ContactSurface):
    """A hinged flap, shut until pushed with more than `hold_force`, then swinging about its hinge."""

    kind: Literal["flap"]
    hinge: Vector3 = Field(description="a point on the hinge line, base frame [m]")
    axis: Vector3 = Field(description="unit hinge axis; a positive angle turns the flap by the right-hand rule")
    normal: Vector3 = Field(description="unit normal of the shut flap, into free space (towards the robot)")
    hold_force: float = Field(gt=0.0, description="normal force that breaks the tape [N]")
    inertia: float = Field(2e-4, gt=0.0, description="flap inertia about the hinge [kg m^2]")
    spring: float = Field(0.05, ge=0.0, description="torsional spring towards rest_angle [N m/rad]")
    hinge_damping: float = Field(1e-3, ge=0.0, description="hinge damping [N m s/rad]")
    rest_angle: float = Field(0.0, description="angle the spring pulls towards after release [rad]")

    @field_validator("axis", "normal")
    @classmethod
    def _unit(cls, value: list[float]) -> list[float]:
        return unit_vector(value, "axis/normal")


def rotate(vector: Sequence[float], axis: Sequence[float], angle: float) -> Vector:
    """Rodrigues' rotation of `vector` about the unit `axis`."""
    c, s = math.cos(angle), math.sin(angle)
    k_x_v, k_dot_v = cross(axis, vector), dot(axis, vector)
    return tuple(vector[i] * c + k_x_v[i] * s + axis[i] * k_dot_v * (1 - c) for i in range(3))  # type: ignore


@register_obstacle("flap")
class Flap(ObstacleModel):
    Spec = FlapObstacle

    def __init__(self, spec: FlapObstacle, step_s: float):
        super().__init__(spec, step_s)
        self.angle = 0.0
        self.rate = 0.0
        self.released_at: float | None = None

    def _pusher(self, reaction: Reaction) -> Vector:
        """The site pressing on the flap: the reference point nearest its surface."""
        normal = rotate(self.spec.normal, self.spec.axis, self.angle)
        offset = dot(normal, self.spec.hinge)
        return min(reaction.site_refs, key=lambda p: abs(dot(normal, p) - offset))

    def _advance(self, t_s: float, reaction: Reaction) -> None:
        spec = self.spec
        force = reaction.half_space_forces[self.first_half_space] if reaction.half_space_forces else 0.0
        if self.released_at is None:
            if force <= spec.hold_force:
                return
            self.released_at = t_s
        normal = rotate(spec.normal, spec.axis, self.angle)
        pusher = self._pusher(reaction)
        lever = tuple(pusher[i] - spec.hinge[i] for i in range(3))
        reaction_force = tuple(-force * c for c in normal)  # the robot pushes the flap
        torque = dot(cross(lever, reaction_force), spec.axis)
        acceleration = (torque - spec.spring * (self.angle - spec.rest_angle)
                        - spec.hinge_damping * self.rate) / spec.inertia
        self.rate += acceleration * self.step_s
        self.angle += self.rate * self.step_s

    def half_spaces(self, t_s, reaction):
        spec = self.spec
        if not reaction.site_refs:          # placed, not yet stepped (the map scoring asks for t = 0)
            return [(tuple(spec.normal), dot(spec.normal, spec.hinge), (0.0, 0.0, 0.0))]
        self._advance(t_s, reaction)
        normal = rotate(spec.normal, spec.axis, self.angle)
        pusher = self._pusher(reaction)
        lever = tuple(pusher[i] - spec.hinge[i] for i in range(3))
        velocity = tuple(self.rate * c for c in cross(spec.axis, lever))
        return [(normal, dot(normal, spec.hinge), velocity)]
