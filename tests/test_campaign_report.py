"""The campaign report and its JUnit summary, built from a store alone: every section there, the same store giving
the same bytes, the summary valid against the JUnit schema with one failure per unmet judged measurement; and the
page opened in a real browser (Playwright driving headless Chromium): every plot rendered with a size, and no
request leaving the file. Also the campaign file's plan paths: `[*]`, `[name]` and the [base] table."""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import xmlschema

from harness.campaign.judgement import campaign_measurements
from harness.campaign.report import render_campaign_report, write_campaign_outputs
from harness.campaign.resolve import CampaignError, load_campaign
from harness.campaign.schema import Campaign
from harness.campaign.store import ResultStore

JUNIT_XSD = Path(__file__).parent / "data" / "junit.xsd"
ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

MODEL = Campaign.model_validate({
    "campaign": {"name": "synthetic", "plans": ["p.toml"], "design": "search", "unit": "m"},
    "axis": [{"path": "fault[*].step", "low": 1e-6, "high": 1e-3, "scale": "log"},
             {"path": "fault[*].burst", "values": [1, 2, 4]},
             {"path": "plan.seed", "values": [1, 2]}],
    "search": {"axis": "fault[*].step", "tolerance": 0.1, "detectors": ["mo", "dim"],
               "criterion": [{"metric": "{detector}.recall", "op": ">=", "value": 0.8}]},
    "expect": [{"search": "mo", "low": 1e-5, "high": 1e-4}, {"search": "dim", "low": 5e-4}],
})


def _runs() -> list[dict]:
    """A grid of synthetic rows: recall falls with the step, faster with a longer burst; seeds differ a little."""
    rows = []
    for step in (1e-6, 1e-5, 1e-4, 1e-3):
        for burst in (1, 2, 4):
            for seed in (1, 2):
                recall = max(0.0, 1.0 - math.log10(step / 1e-6) * 0.2 * burst - 0.05 * seed)
                rows.append({"key": f"k{step}-{burst}-{seed}", "plan_path": "base/p.toml", "plan": "p",
                             "seed": seed, "verdict": "pass" if recall >= 0.8 else "fail", "reason": "",
                             "axis.fault[*].step": step, "axis.fault[*].burst": burst, "axis.plan.seed": seed,
                             "m.mo.recall": recall, "m.mo.false_alarms": float(burst), "m.dim.recall": recall / 2,
                             "m.dim.false_alarms": 0.0, "m.mo.latency_median": 0.02, "pass.mo.recall": recall >= 0.8,
                             "margin.mo.recall": recall - 0.8, "m.safety.command_timeouts": float(burst - 1),
                             "pass.safety.command_timeouts": burst == 1, "margin.safety.command_timeouts": 1.0 - burst})
    rows.append({"key": "broken", "plan_path": "base/p.toml", "plan": "p", "seed": 1, "verdict": "error",
                 "reason": "fault[0].step: must be > 0", "axis.fault[*].step": 0.0, "axis.plan.seed": 1})
    return rows


def _sweeps(runs: list[dict]) -> list[dict]:
    rows = []
    for run in sorted((r for r in runs if r["verdict"] != "error"), key=lambda r: r["key"])[:6]:
        for factor in (0.5, 1.0, 2.0):
            for detector in ("mo", "dim"):
                rows.append({"key": f"{run['key']}:{detector}:{factor}", "sweep_key": run["key"] + "-s",
                             "run": run["key"], "plan_path": run["plan_path"], "reason": "", "detector": detector,
                             "threshold": 0.01 * factor, "operating": factor == 1.0, "episodes": 5,
                             "true_positives": int(5 - 2 * factor), "recall": (5 - 2 * factor) / 5,
                             "false_alarms": int(4 / factor), "non_contact_time": 12.0,
                             "false_alarms_per_minute": 20 / factor, "latency_median": 0.02,
                             "axis.fault[*].burst": run["axis.fault[*].burst"], "axis.plan.seed": run["seed"]})
    return rows


BREAKPOINTS = [
    {"plan_path": "base/p.toml", "axis.plan.seed": 1, "expect": "mo", "breakpoint": 3e-5, "low": 2.8e-5,
     "high": 3.2e-5, "low_metric": 0.82, "high_metric": 0.79, "probes": 7, "outcome": "flipped",
     "criterion": "mo.recall >= 0.8"},
    {"plan_path": "base/p.toml", "axis.plan.seed": 2, "expect": "mo", "breakpoint": 2e-4, "low": 1.9e-4,
     "high": 2.1e-4, "low_metric": 0.81, "high_metric": 0.7, "probes": 7, "outcome": "flipped",
     "criterion": "mo.recall >= 0.8"},
    {"plan_path": "base/p.toml", "axis.plan.seed": 1, "expect": "dim", "breakpoint": None, "low": 1e-6,
     "high": 1e-3, "low_metric": 0.4, "high_metric": 0.0, "probes": 2,
     "outcome": "no flip in the range (fails at both ends)", "criterion": "dim.recall >= 0.8"},
]


def _page(runs=None) -> str:
    runs = runs if runs is not None else _runs()
    return render_campaign_report(MODEL, runs, _sweeps(runs), BREAKPOINTS,
                                  campaign_measurements(MODEL, runs, BREAKPOINTS))


def test_the_judged_measurements_name_each_breakpoint_and_the_run_errors():
    judged = {(m.name, m.op): m for m in campaign_measurements(MODEL, _runs(), BREAKPOINTS)}
    assert not judged[("campaign.run_errors", "==")].passed                   # the error row
    seed1 = "breakpoint.mo[p.toml, plan.seed=1]"
    seed2 = "breakpoint.mo[p.toml, plan.seed=2]"
    assert judged[(seed1, ">=")].passed and judged[(seed1, "<=")].passed
    assert judged[(seed2, ">=")].passed and not judged[(seed2, "<=")].passed    # 2e-4 above its 1e-4
    assert judged[(seed2, "<=")].margin == pytest.approx(-1e-4) and judged[(seed2, "<=")].unit == "m"
    dim = judged[("breakpoint.dim[p.toml, plan.seed=1]", ">=")]
    assert dim.value is None and not dim.passed                               # no flip: it fails


def test_the_report_has_every_section_and_the_same_store_gives_the_same_bytes():
    page = _page()
    assert page == _page(list(reversed(_runs())))                             # the store's order does not matter
    for text in ("campaign synthetic", "FAIL", "Breakpoints", "mo.recall &gt;= 0.8", "no flip in the range",
                 "recall [1] against fault[*].step", "false alarms [1] against fault[*].burst",
                 "margin of mo.recall", "margin of safety.command_timeouts", "ROC of mo", "ROC of dim",
                 "Runs that ended in error", "fault[0].step: must be &gt; 0"):
        assert text in page, text
    # nothing to fetch: no script, stylesheet, image or import (the SVGs' namespace URIs are names, not requests)
    assert not any(tag in page for tag in ("<script", "<link", "<img", "src=", "@import", "url(http"))
    # seeds as bands: 3 kinds x 2 axes + 1 judged metric x 2 axes band plots, 2 margin maps, 2 ROC, 1 breakpoint
    assert page.count("<svg") == 6 + 2 + 2 + 2 + 1


def test_the_junit_summary_is_valid_and_fails_once_per_unmet_measurement(tmp_path):
    store = ResultStore(tmp_path)
    for row in _runs():
        store.add(row, write=False)
    store.write()
    verdict, measurements = write_campaign_outputs(MODEL, store, {row["key"] for row in store.rows}, BREAKPOINTS)
    assert verdict == "fail"
    junit = tmp_path / "junit.xml"
    xmlschema.XMLSchema(str(JUNIT_XSD)).validate(str(junit))
    text = junit.read_text()
    unmet = sum(1 for m in measurements if m.judged and not m.passed)
    assert unmet == 3 and text.count("<failure") == unmet and f'failures="{unmet}"' in text
    assert (tmp_path / "report.html").read_text().startswith("<!DOCTYPE html>")


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.skip("no Chromium installed (Debian: apt-get install chromium; README, 'The campaign report')")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install '.[test]')")
    with sync_api.sync_playwright() as playwright:
        # the flags keep Chromium from its own background connections, which a closed network refuses
        launched = playwright.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run"])
        yield launched
        launched.close()


def test_the_report_renders_in_a_real_browser_and_loads_nothing(browser, tmp_path):
    path = tmp_path / "report.html"
    path.write_text(_page())
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    requests: list[str] = []
    page.on("request", lambda request: requests.append(request.url))
    page.goto(path.as_uri())
    page.wait_for_load_state("load")
    sizes = page.evaluate("Array.from(document.querySelectorAll('svg')).map(s => { const r = s.getBoundingClientRect();"
                          " return [r.width, r.height, s.querySelectorAll('path').length]; })")
    assert len(sizes) == 13
    assert all(width > 200 and height > 100 and paths > 5 for width, height, paths in sizes), sizes
    assert requests == [path.as_uri()]                                          # the file, and nothing else
    assert page.title() == "campaign synthetic"
    page.close()


def _campaign(folder: Path, text: str) -> Path:
    shutil.copy(ROOT / "test_plans" / "campaigns" / "base" / "tendril-taps-encoders.toml", folder / "plan.toml")
    path = folder / "c.toml"
    path.write_text('[campaign]\nname = "paths"\nplans = ["plan.toml"]\n' + text)
    return path


def test_every_element_a_name_and_the_base_table_set_plan_values(tmp_path, built_fmus):
    path = _campaign(tmp_path, """
[[base.fault]]
name = "tension-drift"
signal = "T_1"
kind = "drift"
rate = 0.0

[[axis]]
path = "fault[*].step"
values = [4e-5]

[[axis]]
path = "fault[tension-drift].rate"
values = [0.5]
""")
    (run,) = load_campaign(path).runs
    faults = run.data["fault"]
    assert [f.get("step") for f in faults] == [4e-5, 4e-5, 4e-5, None]         # every fault with a step
    assert faults[3] == {"name": "tension-drift", "signal": "T_1", "kind": "drift", "rate": 0.5}


@pytest.mark.parametrize("axis, message", [
    ('path = "fault[*].burst"\nvalues = [2]', "no element of the list has 'burst'"),
    ('path = "fault[nobody].step"\nvalues = [1e-5]', "the plan has no element named 'nobody'"),
    ('path = "fault[*].step"\nvalues = [1e-5]\n[[axis]]\npath = "fault[1].step"\nvalues = [2e-5]',
     r"axis fault\[1\].step: .*: axis fault\[\*\].step sets this value too"),
])
def test_a_path_no_element_takes_is_named(tmp_path, axis, message, built_fmus):
    with pytest.raises(CampaignError, match=message):
        load_campaign(_campaign(tmp_path, f"\n[[axis]]\n{axis}\n"))


def test_an_expectation_that_matches_no_search_fails_rather_than_passing_by_silence():
    model = MODEL.model_copy(update={"expect": [MODEL.expect[0].model_copy(update={"plans": "typo-*.toml"})]})
    judged = [m for m in campaign_measurements(model, _runs()[:-1], BREAKPOINTS) if m.name.startswith("breakpoint")]
    assert [(m.name, m.passed, m.value) for m in judged] == [("breakpoint.mo[typo-*.toml]", False, None)]


def test_the_report_pools_only_this_sweep_and_per_factor(tmp_path):
    """Rows of an earlier [sweep] on the same runs stay in the store but not in the report; a relative spec pools
    each run's points by their factor of its own threshold, however the runs' own thresholds differ."""
    model = MODEL.model_copy(update={"sweep": Campaign.model_validate(
        {"campaign": {"name": "s", "plans": ["p"]}, "sweep": {"thresholds": "x0.5,2"}}).sweep, "expect": []})
    runs = [row for row in _runs() if row["verdict"] != "error"]
    store, sweeps = ResultStore(tmp_path), ResultStore(tmp_path, "sweeps.parquet")
    for row in runs:
        store.add(row, write=False)
    digest = model.sweep.digest()
    for index, run in enumerate(runs[:4]):
        own = 0.01 * (index + 1)                     # every run its own threshold
        for factor in (0.5, 1.0, 2.0):
            sweeps.add({"key": f"{run['key']}:mo:{factor}", "sweep_key": f"{run['key']}-{digest}", "run": run["key"],
                        "plan_path": run["plan_path"], "reason": "", "detector": "mo", "threshold": own * factor,
                        "operating": factor == 1.0, "episodes": 4, "true_positives": 4 if factor < 2 else 2,
                        "false_alarms": 3 if factor < 1 else 0, "non_contact_time": 60.0}, write=False)
        sweeps.add({"key": f"{run['key']}:lw:old", "sweep_key": f"{run['key']}-0ld", "run": run["key"],
                    "plan_path": run["plan_path"], "reason": "", "detector": "lw", "threshold": 1.0,
                    "operating": True, "episodes": 4, "true_positives": 4, "false_alarms": 0,
                    "non_contact_time": 60.0}, write=False)
    from harness.campaign import report

    seen = []
    original = report._pooled
    report._pooled = lambda rows, relative: seen.append(original(rows, relative)) or seen[-1]
    try:
        write_campaign_outputs(model, store, {row["key"] for row in runs}, None, sweeps)
    finally:
        report._pooled = original
    page = (tmp_path / "report.html").read_text()
    assert "ROC of mo" in page and "ROC of lw" not in page
    curves = [curve for curve, _ in seen]
    points = sum(len(curve) for curve in curves)
    assert points == 3 * len(curves)                 # three factors, not twelve thresholds
    pooled = np.vstack(curves)
    assert set(np.round(pooled[:, 0], 9)) <= {1.0, 0.5} and set(np.round(pooled[:, 1], 9)) <= {0.0, 3.0}
