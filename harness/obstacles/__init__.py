"""Obstacle kinds, python-can style: each kind is a registered class that owns its plan schema (`Spec`), the plant
slots it needs (half-spaces, spheres) and how it fills them each step. The plan schema's obstacle union is built
from this registry, so a new kind is a new module, never a new branch."""
from __future__ import annotations

from harness.obstacles.base import (OBSTACLE_KINDS, HalfSpace, ObstacleModel, Reaction, SlotNeeds, Sphere,
                                    register_obstacle)
from harness.obstacles import box, flap, plane, plate, sphere  # noqa: F401  (registers the kinds)

__all__ = ["OBSTACLE_KINDS", "HalfSpace", "ObstacleModel", "Reaction", "SlotNeeds", "Sphere", "register_obstacle"]
