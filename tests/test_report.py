"""report.html is reproducible: the same plan and seed give the same report, byte for byte, outside its wall-clock
timing table (the SVG plots carry no date and no random ids); rebuilt from the same result.json it is identical."""
from __future__ import annotations

import json
import re
from pathlib import Path

from harness.outputs.report import report_from_files
from harness.outputs.sinks import write_outputs
from harness.plan.loader import load_plan
from harness.runner import RunOptions, run_plan

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "test_plans" / "tendril" / "static-taps-reference.toml"
TIMING = re.compile(r"<h2>Timing \(wall clock, reported only\)</h2><table>.*?</table>", re.S)


def test_two_runs_give_the_same_report(tmp_path):
    loaded = load_plan(STATIC)
    reports = []
    for attempt in ("a", "b"):
        out = tmp_path / attempt
        folder = write_outputs(run_plan(loaded, RunOptions(out_dir=str(out))), out)
        reports.append((folder / "report.html").read_text())
    first, second = (TIMING.sub("<timing/>", text) for text in reports)
    assert first.count("<timing/>") == 1 and "<svg" in first
    assert "<dc:date>" not in first
    assert first == second
    result = json.loads((tmp_path / "a" / loaded.plan.plan.name / "result.json").read_text())
    assert report_from_files(result, step=result["step"]) == report_from_files(result, step=result["step"]) \
        == reports[0]
