"""What a campaign is judged by, as measurements (harness.measurements): every run came back without an error,
and every breakpoint its [[expect]] names lies within its limits. The campaign's JUnit summary and its report are
sinks on these."""
from __future__ import annotations

import fnmatch
import os
from typing import Any

from harness.campaign.schema import Campaign
from harness.measurements import Measurement, judge


def campaign_measurements(model: Campaign, runs: list[dict[str, Any]], breakpoints: list[dict[str, Any]] | None,
                          sweeps: list[dict[str, Any]] | None = None) -> list[Measurement]:
    errors = sum(row.get("verdict") == "error" for row in runs)
    out = [judge("campaign.run_errors", float(errors), "1", "==", 0.0, None)]
    if model.sweep is not None:
        failed = sum(bool(row.get("reason")) for row in sweeps or [] if not row.get("reason", "").startswith(
            "the run ended in error"))                  # those are counted as run errors already
        out.append(judge("campaign.sweep_errors", float(failed), "1", "==", 0.0, None))
    for expect in model.expect:
        matched = [row for row in breakpoints or [] if row["expect"] == expect.search
                   and fnmatch.fnmatch(os.path.basename(row["plan_path"]), expect.plans)]
        if not matched:       # a typo in `plans`, or no search ran: judged, not passed by silence
            out.append(judge(f"breakpoint.{expect.search}[{expect.plans}]", None, model.campaign.unit or "1",
                             ">=" if expect.low is not None else "<=",
                             expect.low if expect.low is not None else expect.high, expect.id))
        for row in matched:
            name = f"breakpoint.{expect.search}[{breakpoint_label(row)}]"
            for op, limit in ((">=", expect.low), ("<=", expect.high)):
                if limit is not None:
                    out.append(judge(name, row["breakpoint"], model.campaign.unit or "1", op, limit, expect.id))
    return out


def breakpoint_label(row: dict[str, Any]) -> str:
    """`plan.toml, plan.seed=3`: which search a breakpoint row is."""
    others = [f"{key.removeprefix('axis.')}={row[key]}" for key in sorted(row) if key.startswith("axis.")]
    return ", ".join([os.path.basename(row["plan_path"]), *others])


def verdict(measurements: list[Measurement]) -> str:
    return "pass" if all(m.passed for m in measurements if m.judged) else "fail"
