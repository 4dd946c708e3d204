"""The campaign file's schema, in code like the plan's (exported by `harness campaign schema`): the campaign's
name, base plans (paths or globs, relative to the campaign file), design and store, and its axes."""
from __future__ import annotations

import hashlib
import json
import re
from typing import Any, Literal, Union

from pydantic import Field, model_validator

from harness.plan.fields import Strict

#: an axis path: plan keys joined by dots, a list element by its index in brackets (`fault[0].rate`)
PATH_PATTERN = r"^[A-Za-z_][A-Za-z0-9_-]*(\[[0-9]+\])*(\.[A-Za-z_][A-Za-z0-9_-]*(\[[0-9]+\])*)*$"
AxisValue = Union[int, float, str, bool]


class Axis(Strict):
    """One plan value the campaign varies. Either `values` (the grid takes each, a Latin hypercube picks among
    them), or a range `low`..`high` on a `linear` or `log` scale: the grid takes `count` points on it, a Latin
    hypercube samples it. `integer` rounds a range's points (a seed, a burst length)."""

    path: str = Field(pattern=PATH_PATTERN, description="the plan value to set: keys joined by dots, list "
                                                        "elements by index, e.g. fault[0].rate or plan.seed")
    values: list[AxisValue] | None = Field(None, min_length=1, description="the values to take")
    low: float | None = Field(None, description="the range's low end")
    high: float | None = Field(None, description="the range's high end")
    scale: Literal["linear", "log"] = Field("linear", description="how points spread over the range")
    count: int | None = Field(None, ge=1, le=10_000, description="grid points on the range (both ends included)")
    integer: bool = Field(False, description="round the range's points to whole numbers")

    @model_validator(mode="after")
    def _one_kind(self) -> "Axis":
        ranged = self.low is not None or self.high is not None
        if (self.values is None) == (not ranged):
            raise ValueError(f"axis {self.path}: give values, or low and high, not both or neither")
        if ranged:
            if self.low is None or self.high is None or not self.low < self.high:
                raise ValueError(f"axis {self.path}: low {self.low} must be below high {self.high}")
            if self.scale == "log" and not self.low > 0.0:
                raise ValueError(f"axis {self.path}: a log scale needs low > 0 (got {self.low})")
        elif self.count is not None:
            raise ValueError(f"axis {self.path}: count is for a range; values are taken as given")
        return self


class CampaignSection(Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", description="campaign name (its default store)")
    plans: list[str] = Field(min_length=1, description="base plans: paths or globs relative to this file")
    design: str = Field("grid", description="how the axes' points are picked: grid, lhs or "
                                                "search (a breakpoint search, with its [search] table)")
    samples: int | None = Field(None, ge=1, le=1_000_000, description="lhs: how many points")
    seed: int = Field(0, ge=0, lt=2**63, description="lhs: the sampler's seed")
    store: str | None = Field(None, description="the result store's folder (default out/campaigns/<name>)")


class SearchSection(Strict):
    """A breakpoint search: for each combination of the other axes' values (a grid), bisect `axis` between its
    low and high until the plans' expectation on `expect` flips, to `tolerance`: a fraction of the value on a log
    axis (the bracket's high ÷ low at most 1 + tolerance), the axis's own unit on a linear one (an integer axis
    stops at neighbours)."""

    axis: str = Field(pattern=PATH_PATTERN, description="the path of the axis to bisect (an axis with a range)")
    expect: str = Field(min_length=1, description="the metric of the plans' [[expect]] whose pass flips")
    tolerance: float = Field(gt=0.0, description="the final bracket's width (a fraction on a log axis)")


class SweepSection(Strict):
    """Threshold sweeps without a rerun (harness.sweep): after each run, its CAN log replayed through the DUT's
    offline path and every threshold's events scored against the run's truth, stored in `sweeps.parquet`."""

    detectors: list[str] | None = Field(None, min_length=1, description="the detectors to sweep (default: every "
                                                                        "one the run's DUT runs)")
    thresholds: str = Field("x0.1:10:25", description="a,b,c or LOW:HIGH:COUNT (log-spaced); with x in front, "
                                                      "factors of each run's own threshold")

    def digest(self) -> str:
        """What a stored sweep is keyed by besides its run."""
        return hashlib.sha256(json.dumps(self.model_dump(), sort_keys=True).encode()).hexdigest()[:12]


class Campaign(Strict):
    campaign: CampaignSection
    axis: list[Axis] = Field(default_factory=list, description="the plan values varied, one [[axis]] each")
    search: SearchSection | None = Field(None, description="design = search: what to bisect until what flips")
    sweep: SweepSection | None = Field(None, description="threshold sweeps over every run's recorded log")

    @model_validator(mode="after")
    def _distinct_paths(self) -> "Campaign":
        paths = [axis.path for axis in self.axis]
        twice = sorted({path for path in paths if paths.count(path) > 1})
        if twice:
            raise ValueError(f"axis {twice[0]} is given twice")
        return self

    @model_validator(mode="after")
    def _search_complete(self) -> "Campaign":
        searching = self.campaign.design == "search"
        if searching != (self.search is not None):
            raise ValueError("design = 'search' and a [search] table go together")
        if searching:
            axis = next((axis for axis in self.axis if axis.path == self.search.axis), None)
            if axis is None or axis.values is not None:
                raise ValueError(f"search.axis {self.search.axis} must be one of the [[axis]] paths, with a range")
        return self

    def searched_axis(self) -> Axis:
        return next(axis for axis in self.axis if axis.path == self.search.axis)


def json_schema() -> dict[str, Any]:
    schema = Campaign.model_json_schema()
    schema["title"] = "contact-robot HIL rig campaign"
    return schema


def split_path(path: str) -> list[str | int]:
    """`fault[0].rate` -> ["fault", 0, "rate"]."""
    parts: list[str | int] = []
    for key, indices in re.findall(r"([A-Za-z_][A-Za-z0-9_-]*)((?:\[[0-9]+\])*)", path):
        parts.append(key)
        parts.extend(int(index) for index in re.findall(r"\[([0-9]+)\]", indices))
    return parts
