"""The designs that pick a campaign's points, a registry found by name (`design = "grid"`): each turns the axes into
a list of points, a point being one value per axis path."""
from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from harness.campaign.schema import Axis, Campaign, CampaignSection
from harness.registry import registrar

Point = dict[str, Any]
Design = Callable[[Sequence[Axis], CampaignSection], list[Point]]
DESIGNS: dict[str, Design] = {}
register_design = registrar(DESIGNS)      # the rig's plugin registry (a design is a function, not a class)


def points(axes: Sequence[Axis], section: CampaignSection) -> list[Point]:
    """The design's points (one empty point when there are no axes: each plan runs once as it is)."""
    if section.design not in DESIGNS:
        raise ValueError(f"design {section.design!r} is not one of {', '.join(sorted(DESIGNS))}")
    return DESIGNS[section.design](axes, section) if axes else [{}]


@register_design("grid")
def grid(axes: Sequence[Axis], section: CampaignSection) -> list[Point]:
    """Every combination of the axes' values (a range: `count` points, both ends included; 2 without a count)."""
    columns = [axis.values if axis.values is not None else range_points(axis) for axis in axes]
    return [{axis.path: value for axis, value in zip(axes, combination)} for combination in itertools.product(*columns)]


@register_design("lhs")
def latin_hypercube(axes: Sequence[Axis], section: CampaignSection) -> list[Point]:
    """`samples` points of a Latin hypercube (scipy.stats.qmc, seeded by the campaign's `seed`): each axis's range
    cut into `samples` equal strata (equal in log on a log scale), one point in each; an axis of values takes the
    value its stratum falls in."""
    from scipy.stats import qmc

    if section.samples is None:
        raise ValueError("design lhs needs campaign.samples")
    unit = qmc.LatinHypercube(d=len(axes), seed=section.seed).random(n=section.samples)
    return [{axis.path: at(axis, float(u)) for axis, u in zip(axes, row)} for row in unit]


def other_points(model: Campaign) -> list[dict[str, Any]]:
    """The grid of every axis but the searched one (one empty point when there is no other)."""
    others = [axis for axis in model.axis if axis.path != model.search.axis]
    columns = [axis.values if axis.values is not None else range_points(axis) for axis in others]
    return [{axis.path: value for axis, value in zip(others, combination)}
            for combination in itertools.product(*columns)]


def first_round(model: Campaign) -> list[dict[str, Any]]:
    """The searched axis at its low and its high end, for every combination of the others."""
    axis = model.searched_axis()
    ends = [int(round(end)) if axis.integer else float(end) for end in (axis.low, axis.high)]
    return [{**point, axis.path: end} for point in other_points(model) for end in ends]


def range_points(axis: Axis) -> list[Any]:
    """A range's grid points: `count` of them, both ends included (2 without a count)."""
    count = axis.count or 2
    fractions = [k / (count - 1) for k in range(count)] if count > 1 else [0.0]
    return [at(axis, fraction) for fraction in fractions]


def at(axis: Axis, fraction: float) -> Any:
    """The axis's value a fraction of the way along it (of the values: the one whose share holds the fraction)."""
    if axis.values is not None:
        return axis.values[min(int(fraction * len(axis.values)), len(axis.values) - 1)]
    if axis.scale == "log":
        value = math.exp(math.log(axis.low) + fraction * (math.log(axis.high) - math.log(axis.low)))
    else:
        value = axis.low + fraction * (axis.high - axis.low)
    value = min(max(value, axis.low), axis.high)
    return int(round(value)) if axis.integer else float(np.float64(value))
