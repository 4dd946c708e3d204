"""Campaign throughput (issue 15): runs per hour of a 10 s Tendril plan (test_plans/tendril/static-taps-reference.toml
run for 10 s instead of its 4, seeds as the one axis) through `harness campaign` on 1 and on 2 local Dask workers, against the same runs through
bare `run_plan` calls in one process; the campaign's overhead per run and its scaling. Each campaign starts from an
empty store; the cluster's start is timed apart from the runs. Prints figures; asserts nothing."""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

from harness.campaign.engine import CampaignRunner, EngineOptions
from harness.campaign.resolve import load_campaign
from harness.campaign.store import ResultStore
from harness.plan.loader import load_plan_data
from harness.runner import RunOptions, run_plan

PLAN = Path(__file__).resolve().parents[1] / "test_plans" / "tendril" / "static-taps-reference.toml"
RUNS = 64


def campaign_file(folder: Path) -> Path:
    plan = folder / "plan.toml"
    plan.write_text(PLAN.read_text().replace("duration = 4.0", "duration = 10.0", 1))
    path = folder / "bench.toml"
    path.write_text(f"""[campaign]
name = "bench"
plans = ["{plan}"]
store = "{folder / 'store'}"

[[axis]]
path = "plan.seed"
values = {list(range(1, RUNS + 1))}
""")
    return path


def bare(campaign) -> float:
    """Seconds for the campaign's runs as bare run_plan calls, one after another."""
    started = time.perf_counter()
    for spec in campaign.runs:
        run_plan(load_plan_data(spec.data, spec.source), RunOptions())
    return time.perf_counter() - started


def through_campaign(workers: int) -> tuple[float, float]:
    """(seconds to start the local cluster, seconds for the runs through it into the store)."""
    with tempfile.TemporaryDirectory() as folder:
        campaign = load_campaign(campaign_file(Path(folder)))
        store = ResultStore(campaign.store)
        with CampaignRunner(campaign, EngineOptions(workers=workers, progress=False), store) as runner:
            started = time.perf_counter()
            runner._connect()
            startup = time.perf_counter() - started
            started = time.perf_counter()
            runner.run(campaign.runs)
            elapsed = time.perf_counter() - started
        assert runner.outcome.ran == RUNS and runner.outcome.errors == 0
    return startup, elapsed


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        campaign = load_campaign(campaign_file(Path(folder)))
    bare_s = bare(campaign)
    (start_one, one), (start_two, two) = through_campaign(1), through_campaign(2)
    per_hour = lambda seconds: RUNS / seconds * 3600.0      # noqa: E731
    print(f"Campaign throughput, {RUNS} runs of the 10 s Tendril reference plan (seeds 1..{RUNS}), the store written "
          "after every batch of finished runs:")
    print(f"  bare run_plan, one process:  {per_hour(bare_s):7.0f} runs/h ({bare_s / RUNS:.3f} s a run)")
    print(f"  campaign, 1 worker:          {per_hour(one):7.0f} runs/h, overhead {one / bare_s - 1.0:+.1%} a run "
          f"(target <= 10 %); the cluster started in {start_one:.1f} s")
    print(f"  campaign, 2 workers:         {per_hour(two):7.0f} runs/h, scaling {one / two:.2f}x (target >= 1.8x, "
          f">= 1000 runs/h); the cluster started in {start_two:.1f} s")


if __name__ == "__main__":
    main()
