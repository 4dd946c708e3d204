"""The breakpoint search (`design = "search"`): for each base plan and each combination of the other axes' values,
the searched axis is bisected between its low and high end until the plans' expectation on one metric flips, to
the stated tolerance; every probe is an ordinary run (keyed and stored like any other, so a second call replays the
search from the store). Each search ends with its breakpoint and the metric on each side of it."""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

from harness.campaign.designs import other_points
from harness.campaign.resolve import PlanResolver, ResolvedCampaign
from harness.campaign.schema import Axis, SearchSection
from harness.interrupts import INTERRUPTS

BREAKPOINTS_FILE = "breakpoints.parquet"


@dataclass
class Bracket:
    """One search: the other axes' point, the bracket [low, high] around the flip and each end's row."""

    plan: PlanResolver
    point: dict[str, Any]
    expect: str                    # what this search follows: an expectation's metric, or a detector
    low: Any
    high: Any
    rows: dict[Any, dict[str, Any]] = field(default_factory=dict)
    outcome: str = ""              # why the search ended: "flipped", "no flip in the range", an error

    def done(self, axis: Axis, tolerance: float) -> bool:
        if self.outcome:
            return True
        if self.middle(axis) in (self.low, self.high):   # the tolerance is finer than the axis can be cut
            return True
        if axis.integer:
            return self.high - self.low <= max(1, round(tolerance))
        if axis.scale == "log":
            return self.high / self.low <= 1.0 + tolerance
        return self.high - self.low <= tolerance

    def middle(self, axis: Axis) -> Any:
        if axis.scale == "log":
            middle = math.sqrt(self.low * self.high)
        else:
            middle = 0.5 * (self.low + self.high)
        return _value(axis, middle)


def run_search(campaign: ResolvedCampaign, runner) -> list[dict[str, Any]]:
    """Every search to its end, probing all brackets' middles of a round together; the breakpoint table (also
    written to `breakpoints.parquet` beside the store)."""
    model = campaign.model
    axis, search = model.searched_axis(), model.search
    brackets = [Bracket(plan, point, metric, _value(axis, axis.low), _value(axis, axis.high))
                for plan in campaign.plans for point in other_points(model) for metric in search.targets()]
    _probe(runner, brackets, axis, [(b, b.low) for b in brackets] + [(b, b.high) for b in brackets])
    for bracket in brackets:
        _start(bracket, search)
    while not INTERRUPTS.received:
        active = [b for b in brackets if not b.done(axis, search.tolerance)]
        if not active:
            break
        probes = [(b, b.middle(axis)) for b in active]
        _probe(runner, active, axis, probes)
        for bracket, value in probes:
            _narrow(bracket, value, search)
    table = [_table_row(b, axis, search) for b in brackets]
    _write(runner.store.folder, table)
    return table


def _probe(runner, brackets: list[Bracket], axis: Axis, probes: list[tuple[Bracket, Any]]) -> None:
    """Run the probes (searches of several metrics at one value share the run)."""
    specs = [(bracket, value, bracket.plan.spec({**bracket.point, axis.path: value})) for bracket, value in probes]
    rows = runner.run([spec for _, _, spec in specs])
    for bracket, value, spec in specs:
        if spec.key in rows:
            bracket.rows[value] = rows[spec.key]


def _start(bracket: Bracket, search: SearchSection) -> None:
    expect = bracket.expect
    low, high = (search.passed(bracket.rows.get(end), expect) for end in (bracket.low, bracket.high))
    if low is None or high is None:
        end = bracket.low if low is None else bracket.high
        bracket.outcome = (f"no pass/fail of {expect or 'the criteria'} at {end!r}: "
                           f"{_why_none(bracket.rows.get(end), search, expect)}")
    elif low == high:
        bracket.outcome = f"no flip in the range ({'passes' if low else 'fails'} at both ends)"


def _narrow(bracket: Bracket, value: Any, search: SearchSection) -> None:
    passed = search.passed(bracket.rows.get(value), bracket.expect)
    if passed is None:
        reason = _why_none(bracket.rows.get(value), search, bracket.expect)
        bracket.outcome = f"no pass/fail of {bracket.expect or 'the criteria'} at {value!r}: {reason}"
    elif passed == search.passed(bracket.rows[bracket.low], bracket.expect):
        bracket.low = value
    else:
        bracket.high = value


def _why_none(row: dict[str, Any] | None, search: SearchSection, target: str) -> str:
    if row is None:
        return "the run is not stored"
    if row.get("verdict") == "error":
        return row.get("reason") or "the run ended in error"
    metric = search.metric(target)
    if f"m.{metric}" not in row:
        return f"the runs report no {metric} (the plan's DUT does not run it)"
    return "the plans judge no expectation on it" if search.expect is not None else f"{metric} has no value"


def _table_row(bracket: Bracket, axis: Axis, search: SearchSection) -> dict[str, Any]:
    expect = bracket.expect
    row: dict[str, Any] = {"plan_path": str(bracket.plan.plan_path)}
    row.update({f"axis.{path}": value for path, value in bracket.point.items()})
    flipped = not bracket.outcome
    low, high = bracket.rows.get(bracket.low, {}), bracket.rows.get(bracket.high, {})
    breakpoint = (math.sqrt(bracket.low * bracket.high) if axis.scale == "log" else
                  0.5 * (bracket.low + bracket.high)) if flipped else None
    row.update({"searched": axis.path, "expect": expect, "outcome": bracket.outcome or "flipped",
                "breakpoint": breakpoint, "low": bracket.low, "high": bracket.high,
                "low_passes": search.passed(low, expect), "high_passes": search.passed(high, expect),
                "metric": search.metric(expect), "low_metric": low.get(f"m.{search.metric(expect)}"),
                "high_metric": high.get(f"m.{search.metric(expect)}"), "criterion": search.describe(expect),
                "probes": len(bracket.rows)})
    return row


def _value(axis: Axis, value: float) -> Any:
    return int(round(value)) if axis.integer else float(value)


def _write(folder, table: list[dict[str, Any]]) -> None:
    import pyarrow as pa

    from harness.campaign.store import write_atomically

    folder.mkdir(parents=True, exist_ok=True)
    write_atomically(pa.Table.from_pylist(table), folder / BREAKPOINTS_FILE)


def format_table(table: list[dict[str, Any]]) -> str:
    """The breakpoint table as text: one line per search."""
    if not table:
        return "no searches"
    others = sorted({key for row in table for key in row if key.startswith("axis.")})
    header = ["plan", *[key.removeprefix("axis.") for key in others], "search", "breakpoint", "low (metric)",
              "high (metric)", "probes", "outcome"]
    lines = [header]
    for row in table:
        lines.append([os.path.basename(row["plan_path"]), *[_text(row.get(key)) for key in others],
                      row["expect"], _text(row["breakpoint"]), f"{_text(row['low'])} ({_text(row['low_metric'])})",
                      f"{_text(row['high'])} ({_text(row['high_metric'])})", str(row["probes"]), row["outcome"]])
    widths = [max(len(line[k]) for line in lines) for k in range(len(header))]
    return "\n".join("  ".join(cell.ljust(width) for cell, width in zip(line, widths)).rstrip() for line in lines)


def _text(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
