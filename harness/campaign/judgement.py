"""What a campaign is judged by, as measurements (harness.measurements): every run came back without an error,
and every breakpoint its [[expect]] names lies within its limits. The campaign's JUnit summary and its report are
sinks on these."""
from __future__ import annotations

import fnmatch
import os
from typing import Any

from harness.campaign.schema import Campaign
from harness.measurements import Measurement, judge


def campaign_measurements(model: Campaign, runs: list[dict[str, Any]],
                          breakpoints: list[dict[str, Any]] | None) -> list[Measurement]:
    errors = sum(row.get("verdict") == "error" for row in runs)
    out = [judge("campaign.run_errors", float(errors), "1", "==", 0.0, None)]
    for expect in model.expect:
        for row in breakpoints or []:
            plan = os.path.basename(row["plan_path"])
            if row["expect"] != expect.search or not fnmatch.fnmatch(plan, expect.plans):
                continue
            name = f"breakpoint.{expect.search}[{breakpoint_label(row)}]"
            value = row["breakpoint"]
            for op, limit in ((">=", expect.low), ("<=", expect.high)):
                if limit is not None:
                    out.append(judge(name, value, model.campaign.unit or "1", op, limit, expect.id))
    return out


def breakpoint_label(row: dict[str, Any]) -> str:
    """`plan.toml, plan.seed=3`: which search a breakpoint row is."""
    others = [f"{key.removeprefix('axis.')}={row[key]}" for key in sorted(row) if key.startswith("axis.")]
    return ", ".join([os.path.basename(row["plan_path"]), *others])


def verdict(measurements: list[Measurement]) -> str:
    return "pass" if all(m.passed for m in measurements if m.judged) else "fail"
