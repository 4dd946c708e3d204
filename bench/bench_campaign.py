"""Campaign throughput (issue 15): runs per hour of a 10 s Tendril plan (test_plans/tendril/static-taps-reference.toml
run for 10 s instead of its 4, seeds as the one axis) through `harness campaign` on 1 and on 2 local Dask workers, against the same runs through
bare `run_plan` calls in one process and in two; the campaign's overhead per run and its scaling. Each campaign starts from an
empty store; the cluster's start (its workers' imports among it) is timed apart from the runs. Prints figures; asserts nothing."""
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
ROUNDS = 3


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


def _half(seeds: list[int]) -> None:
    """Bare run_plan calls in a process of their own (the host's parallel ceiling, no Dask)."""
    with tempfile.TemporaryDirectory() as folder:
        campaign = load_campaign(campaign_file(Path(folder)))
    for spec in campaign.runs:
        if spec.data["plan"]["seed"] in seeds:
            run_plan(load_plan_data(spec.data, spec.source), RunOptions())


def bare_two_processes() -> float:
    """Seconds for the runs as bare run_plan calls split over two processes started beforehand."""
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    halves = [list(range(1, RUNS + 1))[k::2] for k in (0, 1)]
    with context.Pool(2) as pool:
        pool.map(_warm_process, [0, 1])            # their imports before the clock, as the workers'
        started = time.perf_counter()
        pool.map(_half, halves)
        return time.perf_counter() - started


def _warm_process(_: int) -> None:
    _warm()


def _warm() -> None:
    import harness.campaign.engine  # noqa: F401
    import harness.runner  # noqa: F401


def through_campaign(workers: int) -> tuple[float, float]:
    """(seconds to start the local cluster, seconds for the runs through it into the store)."""
    with tempfile.TemporaryDirectory() as folder:
        campaign = load_campaign(campaign_file(Path(folder)))
        store = ResultStore(campaign.store)
        with CampaignRunner(campaign, EngineOptions(workers=workers, progress=False), store) as runner:
            started = time.perf_counter()
            # the workers' imports are a cost of their start, as the bare loop's are of this process's
            runner._connect().run(_warm)
            startup = time.perf_counter() - started
            started = time.perf_counter()
            runner.run(campaign.runs)
            elapsed = time.perf_counter() - started
        assert runner.outcome.ran == RUNS and runner.outcome.errors == 0
    return startup, elapsed


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        campaign = load_campaign(campaign_file(Path(folder)))
    # rounds of the three, interleaved, each figure its best round: the host's speed drifts by 15-30 % a minute
    rounds = [(bare(campaign), through_campaign(1), through_campaign(2), bare_two_processes())
              for _ in range(ROUNDS)]
    bare_s = min(r[0] for r in rounds)
    start_one, one = min((r[1] for r in rounds), key=lambda timing: timing[1])
    start_two, two = min((r[2] for r in rounds), key=lambda timing: timing[1])
    ceiling = min(r[3] for r in rounds)
    per_hour = lambda seconds: RUNS / seconds * 3600.0      # noqa: E731
    print(f"Campaign throughput, {RUNS} runs of the 10 s Tendril reference plan (seeds 1..{RUNS}), the store written "
          f"after every batch of finished runs; the best of {ROUNDS} interleaved rounds:")
    print(f"  bare run_plan, one process:  {per_hour(bare_s):7.0f} runs/h ({bare_s / RUNS:.3f} s a run)")
    print(f"  campaign, 1 worker:          {per_hour(one):7.0f} runs/h, overhead {one / bare_s - 1.0:+.1%} a run "
          f"(target <= 10 %); the cluster started (and imported) in {start_one:.1f} s")
    print(f"  campaign, 2 workers:         {per_hour(two):7.0f} runs/h, scaling {one / two:.2f}x (target >= 1.8x, "
          f">= 1000 runs/h); the cluster started in {start_two:.1f} s")
    print(f"  bare run_plan in 2 processes:{per_hour(ceiling):7.0f} runs/h, {bare_s / ceiling:.2f}x one process: "
          f"the host's own ceiling for 2 workers (Dask reaches {ceiling / two:.0%} of it)")
    print("  every round (bare s, 1 worker s, 2 workers s, bare in 2 processes s): "
          + ", ".join(f"({b:.1f}, {o[1]:.1f}, {t[1]:.1f}, {c:.1f})" for b, o, t, c in rounds))


if __name__ == "__main__":
    main()
