"""A plan as the loader hands it on: the validated schema, where it came from, and the robot and FMU interface it
was checked against (so a run never looks them up again)."""
from __future__ import annotations

from dataclasses import dataclass

from harness.plan.schema import Plan
from harness.plant_interface import PlantInterface
from harness.robot import Robot


@dataclass(frozen=True)
class LoadedPlan:
    plan: Plan
    path: str
    sha256: str
    text: str
    robot: Robot
    interface: PlantInterface
