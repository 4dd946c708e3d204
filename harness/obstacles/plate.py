"""A plate moving into the robot (an impact of kind "plate"): a half-space whose offset along its normal follows
a piecewise-linear path; the force comes from the plant's contact model."""
from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator

from harness.obstacles.base import ObstacleModel, PiecewiseLinear
from harness.plan.fields import ContactSurface, Vector3, path_times, unit_vector


class PlateImpact(ContactSurface):
    """A plate moving into the robot: a half-space whose offset along its normal follows a piecewise-linear path;
    the force comes from the FMU's contact model."""

    kind: Literal["plate"]
    normal: Vector3 = Field(description="unit normal of the plate face, pointing into free space (at the robot)")
    path: list[Annotated[list[float], Field(min_length=2, max_length=2)]] = Field(
        min_length=2, description="[[t, offset], ...]: plate face at normal.x = offset [s, m]; linear between")

    @field_validator("normal")
    @classmethod
    def _unit(cls, value: list[float]) -> list[float]:
        return unit_vector(value, "normal")

    @field_validator("path")
    @classmethod
    def _increasing(cls, value: list[list[float]]) -> list[list[float]]:
        return path_times(value)


class Plate(ObstacleModel):
    """A plate face at normal.x = offset(t), offset piecewise linear along the path; velocity from its slope.
    Not in the obstacle registry: plates are impacts (`[[impact]] kind = "plate"`), placed like obstacles."""

    kind = "plate"
    Spec = PlateImpact

    def __init__(self, spec: PlateImpact, step_s: float):
        super().__init__(spec, step_s)
        self._path = PiecewiseLinear(spec.path)

    def offset_and_rate(self, t_s: float) -> tuple[float, float]:
        (offset,), (rate,) = self._path.at(t_s)
        return offset, rate

    def half_spaces(self, t_s, reaction):
        offset, rate = self.offset_and_rate(t_s)
        normal = tuple(self.spec.normal)
        return [(normal, offset, tuple(rate * c for c in normal))]
