"""The campaign file's schema, in code like the plan's (exported by `harness campaign schema`): the campaign's
name, base plans (paths or globs, relative to the campaign file), design and store, and its axes."""
from __future__ import annotations

import hashlib
import json
import re
from typing import Annotated, Any, Literal, Union

from pydantic import Field, model_validator

from harness.measurements import OPERATORS
from harness.plan.fields import Strict

#: an axis path: plan keys joined by dots, a list element by its index or its `name` in brackets (`fault[0].rate`,
#: `fault[tau4].step`), or every element that has the next key (`fault[*].step`)
_SELECT = r"(\[([0-9]+|[A-Za-z_][A-Za-z0-9_-]*|\*)\])*"
PATH_PATTERN = rf"^[A-Za-z_][A-Za-z0-9_-]*{_SELECT}(\.[A-Za-z_][A-Za-z0-9_-]*{_SELECT})*$"
AxisValue = Union[int, float, str, bool]


class Axis(Strict):
    """One plan value the campaign varies. Either `values` (the grid takes each, a Latin hypercube picks among
    them), or a range `low`..`high` on a `linear` or `log` scale: the grid takes `count` points on it, a Latin
    hypercube samples it. `integer` rounds a range's points (a seed, a burst length)."""

    path: str = Field(pattern=PATH_PATTERN, description="the plan value to set: keys joined by dots, list "
                                                        "elements by index, e.g. fault[0].rate or plan.seed")
    also: list[Annotated[str, Field(pattern=PATH_PATTERN)]] = Field(
        default_factory=list, description="more plan values that take the same value (the three tendons' encoders "
                                          "of one resolution: fault[1].step, fault[2].step)")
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
    description: str = Field("", description="what the campaign asks, for its report")
    tags: list[str] = Field(default_factory=list, description="markers for `pytest test_plans/` (slow, regression)")
    unit: str = Field("", description="the searched axis's unit, for the breakpoint table and plots (m, 1/s)")


class Criterion(Strict):
    """One condition of a search's own pass: `metric` `op` `value` on a run's measurement; `{detector}` in the
    metric stands for each of the search's detectors."""

    metric: str = Field(min_length=1, description="a measurement name, e.g. {detector}.recall")
    op: Literal[">=", "<=", ">", "<"] = Field(description="how the value compares with the limit")
    value: float = Field(description="the limit")

    def holds(self, row: dict[str, Any], detector: str) -> bool | None:
        value = row.get(f"m.{self.metric_for(detector)}")
        if not isinstance(value, (int, float)) or value != value:
            return None
        return OPERATORS[self.op](value, self.value)

    def metric_for(self, detector: str) -> str:
        return self.metric.replace("{detector}", detector)


class SearchSection(Strict):
    """A breakpoint search: for each combination of the other axes' values (a grid), bisect `axis` between its
    low and high until a pass flips, to `tolerance`: a fraction of the value on a log axis (the bracket's high ÷
    low at most 1 + tolerance), the axis's own unit on a linear one (an integer axis stops at neighbours). The pass
    is the plans' [[expect]] on `expect` (a list: one search each), or the campaign's own `criterion` list, all of
    which must hold (with `detectors`: one search each, `{detector}` in a criterion's metric standing for it)."""

    axis: str = Field(pattern=PATH_PATTERN, description="the path of the axis to bisect (an axis with a range)")
    expect: Union[str, list[str], None] = Field(None, description="the metric of the plans' [[expect]] whose pass "
                                                                  "flips; a list: one search each")
    criterion: list[Criterion] = Field(default_factory=list, description="the campaign's own pass instead: all hold")
    detectors: list[str] = Field(default_factory=list, description="with criterion: one search per detector")
    tolerance: float = Field(gt=0.0, description="the final bracket's width (a fraction on a log axis)")

    @model_validator(mode="after")
    def _one_pass(self) -> "SearchSection":
        if (self.expect is None) == (not self.criterion):
            raise ValueError("search: give expect (the plans' expectations) or criterion (its own), one of them")
        templated = any("{detector}" in c.metric for c in self.criterion)
        if templated != bool(self.detectors):
            raise ValueError("search: detectors and {detector} in a criterion's metric go together")
        if self.expect is not None and not self.targets():
            raise ValueError("search.expect names no metric")
        return self

    def targets(self) -> list[str]:
        """What each search follows: an expectation's metric, or a detector (or "" for plain criteria)."""
        if self.expect is not None:
            return [self.expect] if isinstance(self.expect, str) else list(self.expect)
        return list(self.detectors) or [""]

    def passed(self, row: dict[str, Any] | None, target: str) -> bool | None:
        """The pass of one search's target in a run's row; None where the row has none (an error, no value)."""
        if row is None:
            return None
        if self.expect is not None:
            return row.get(f"pass.{target}")
        holds = [criterion.holds(row, target) for criterion in self.criterion]
        return None if None in holds else all(holds)

    def metric(self, target: str) -> str:
        """The metric a search reports on each side of its breakpoint."""
        return target if self.expect is not None else self.criterion[0].metric_for(target)

    def describe(self, target: str) -> str:
        if self.expect is not None:
            return f"the plans' expectation on {target}"
        return " and ".join(f"{c.metric_for(target)} {c.op} {c.value:g}" for c in self.criterion)


class SweepSection(Strict):
    """Threshold sweeps without a rerun (harness.sweep): after each run, its CAN log replayed through the DUT's
    offline path and every threshold's events scored against the run's truth, stored in `sweeps.parquet`."""

    detectors: list[str] | None = Field(None, min_length=1, description="the detectors to sweep (default: every "
                                                                        "one the run's DUT runs)")
    thresholds: str = Field("x0.1:10:25", description="a,b,c or LOW:HIGH:COUNT (log-spaced); with x in front, "
                                                      "factors of each run's own threshold")

    @model_validator(mode="after")
    def _spec_usable(self) -> "SweepSection":
        from harness.sweep import SweepError, thresholds_for

        try:
            thresholds_for(self.thresholds, 1.0)
        except SweepError as error:
            raise ValueError(f"sweep.thresholds: {str(error).split(': ', 1)[1]}") from None
        if not self.thresholds.startswith("x") and (self.detectors is None or len(self.detectors) > 1):
            raise ValueError(f"sweep.thresholds {self.thresholds!r}: values in one unit for several detectors; "
                             "name one detector or give factors (x0.1:10:25)")
        return self

    def relative(self) -> bool:
        return self.thresholds.startswith("x")

    def digest(self) -> str:
        """What a stored sweep is keyed by besides its run."""
        return hashlib.sha256(json.dumps(self.model_dump(), sort_keys=True).encode()).hexdigest()[:12]


class BreakpointExpect(Strict):
    """A judged result of the campaign: every breakpoint search of `search` (an expectation's metric or a detector;
    on the base plans whose file name matches `plans`) ends with a breakpoint at or above `low` and at or below
    `high`. A search that found no flip fails it."""

    search: str = Field(min_length=1, description="which searches: a metric of search.expect, or a detector")
    low: float | None = Field(None, description="the least breakpoint allowed")
    high: float | None = Field(None, description="the largest breakpoint allowed")
    plans: str = Field("*", description="a glob on the base plans' file names")
    id: str | None = Field(None, description="a requirement id")

    @model_validator(mode="after")
    def _a_limit(self) -> "BreakpointExpect":
        if self.low is None and self.high is None:
            raise ValueError(f"expect {self.search}: give low, high or both")
        if self.low is not None and self.high is not None and not self.low <= self.high:
            raise ValueError(f"expect {self.search}: low {self.low} is above high {self.high}")
        return self


class Campaign(Strict):
    campaign: CampaignSection
    axis: list[Axis] = Field(default_factory=list, description="the plan values varied, one [[axis]] each")
    search: SearchSection | None = Field(None, description="design = search: what to bisect until what flips")
    sweep: SweepSection | None = Field(None, description="threshold sweeps over every run's recorded log")
    base: dict[str, Any] = Field(default_factory=dict, description="added to every base plan before the axes: a "
                                 "list ([[base.fault]]) is appended to the plan's, a table merged into the plan's")
    expect: list[BreakpointExpect] = Field(default_factory=list, description="judged breakpoints (design = search)")

    @model_validator(mode="after")
    def _distinct_paths(self) -> "Campaign":
        paths = [path for axis in self.axis for path in (axis.path, *axis.also)]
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

    @model_validator(mode="after")
    def _expectations_searched(self) -> "Campaign":
        searched = self.search.targets() if self.search is not None else []
        for expect in self.expect:
            if expect.search not in searched:
                raise ValueError(f"expect {expect.search}: not one of the searches "
                                 f"({', '.join(searched) or 'there is no [search]'})")
        return self

    def searched_axis(self) -> Axis:
        return next(axis for axis in self.axis if axis.path == self.search.axis)


def json_schema() -> dict[str, Any]:
    schema = Campaign.model_json_schema()
    schema["title"] = "contact-robot HIL rig campaign"
    return schema


class Named(str):
    """A list element selected by its `name` key in a path (`fault[tau4]`)."""


EVERY = Named("*")     # every element of a list that has the path's next key


def split_path(path: str) -> list[str | int]:
    """`fault[0].rate` -> ["fault", 0, "rate"]; `fault[tau4].step` -> ["fault", Named("tau4"), "step"]."""
    parts: list[str | int] = []
    for key, selectors in re.findall(r"([A-Za-z_][A-Za-z0-9_-]*)((?:\[[A-Za-z0-9_*-]+\])*)", path):
        parts.append(key)
        parts.extend(int(s) if s.isdigit() else Named(s) for s in re.findall(r"\[([A-Za-z0-9_*-]+)\]", selectors))
    return parts
