"""The requirements matrix: every requirement id the runs' judged measurements name, with each check of it (plan,
measurement, value, limit, margin) and its verdict; judged measurements without an id sit under "(no id)"."""
from __future__ import annotations

import html
from dataclasses import asdict, dataclass
from typing import Any, Callable, Iterable

from harness.json_values import json_safe

NO_ID = "(no id)"
SEVERITY = {"pass": 0, "fail": 1, "error": 2}


@dataclass(frozen=True)
class Check:
    """One judged measurement of one plan that checks a requirement."""
    plan: str
    plan_verdict: str
    measurement: str
    value: float | None
    unit: str
    op: str
    limit: float | None
    margin: float | None
    passed: bool


@dataclass(frozen=True)
class RequirementRow:
    """A requirement and every check of it, in the order of the results given."""
    requirement: str
    verdict: str                      # "pass" | "fail" | "error"
    checks: tuple[Check, ...]


def requirements_matrix(results: Iterable[dict[str, Any]]) -> list[RequirementRow]:
    """The matrix of result.json dicts, one row per requirement id, sorted by id, "(no id)" last."""
    checks: dict[str, list[Check]] = {}
    for result in results:
        for m in result.get("measurements") or []:
            if m.get("op") is None:               # reported only: nothing was required of it
                continue
            checks.setdefault(m.get("id") or NO_ID, []).append(_check(result, m))
    order = sorted(checks, key=lambda requirement: (requirement == NO_ID, requirement))
    return [RequirementRow(r, requirement_verdict(checks[r]), tuple(checks[r])) for r in order]


def _check(result: dict[str, Any], m: dict[str, Any]) -> Check:
    return Check(result["plan"], result.get("verdict", "error"), m["name"], m.get("value"), m.get("unit", ""),
                 m["op"], m.get("limit"), m.get("margin"), bool(m.get("passed")))


def requirement_verdict(checks: Iterable[Check]) -> str:
    """"error" when any plan checking it erred (its numbers cannot be trusted either way), else "fail" when any
    check failed, else "pass"."""
    checks = list(checks)
    if worst(c.plan_verdict for c in checks) == "error":
        return "error"
    return "pass" if all(c.passed for c in checks) else "fail"


def worst(verdicts: Iterable[str]) -> str:
    """The most severe of verdicts; one the rig does not know counts as an error, and none at all passes."""
    known = [v if v in SEVERITY else "error" for v in verdicts]
    return max(known, key=SEVERITY.__getitem__, default="pass")


def overall_verdict(results: Iterable[dict[str, Any]], rows: Iterable[RequirementRow]) -> str:
    """A set of runs passes when every plan and every requirement did: a plan may fail on what no requirement
    names (a golden trace), a requirement on what its plan's verdict hides."""
    return worst([r.get("verdict", "error") for r in results] + [row.verdict for row in rows])


def matrix_json(rows: Iterable[RequirementRow]) -> list[dict[str, Any]]:
    """The matrix as plain JSON-able dicts; NaN and infinities become null (JSON has none)."""
    return [json_safe(asdict(row)) for row in rows]


def matrix_html(rows: Iterable[RequirementRow]) -> str:
    """The matrix as an HTML table fragment: a requirement and its verdict span the rows of its checks."""
    from harness.outputs.report import format_value      # here: verifying a pack needs no plotting stack

    out = ["<table><tr><th>requirement</th><th>verdict</th><th>plan</th><th>plan verdict</th><th>measurement</th>"
           "<th>value</th><th>unit</th><th>limit</th><th>margin</th><th>result</th></tr>"]
    for row in rows:
        span = len(row.checks)
        head = (f"<td rowspan={span}>{html.escape(row.requirement)}</td>"
                f"<td rowspan={span} class={_css(row.verdict)}>{html.escape(row.verdict)}</td>")
        for i, check in enumerate(row.checks):
            out.append("<tr>" + (head if i == 0 else "") + _check_cells(check, format_value) + "</tr>")
    return "".join(out) + "</table>"


def _check_cells(c: Check, number: Callable[[Any], str]) -> str:
    result = "pass" if c.passed else "fail"
    return (f"<td>{html.escape(c.plan)}</td><td class={_css(c.plan_verdict)}>{html.escape(c.plan_verdict)}</td>"
            f"<td>{html.escape(c.measurement)}</td><td class=num>{number(c.value)}</td>"
            f"<td>{html.escape(c.unit)}</td><td>{html.escape(c.op)} {number(c.limit)}</td>"
            f"<td class=num>{number(c.margin)}</td><td class={result}>{result}</td>")


def _css(verdict: str) -> str:
    return verdict if verdict in SEVERITY else "error"
