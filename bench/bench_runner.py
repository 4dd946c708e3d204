"""Closed-loop real-time factor of a 60 s Tendril plan at 1 kHz — sensor chain, bus timing model, the reference
threshold DUT and recording on — its step cost against the bare FMU step, where each microsecond of a step goes
(each component's method timed in place), and the same plan with a sender fault and with a wire fault. Prints
figures; asserts nothing."""
from __future__ import annotations

import tempfile
import time
from collections import defaultdict
from pathlib import Path

from harness import fmus
from harness.plan.loader import load_plan
from harness.runner import Run, RunOptions, WhenBuilt

PLAN = Path(__file__).resolve().parents[1] / "test_plans" / "tendril" / "static-taps-reference.toml"
DURATION = 60.0


def sixty_second_plan(folder: Path) -> Path:
    text = PLAN.read_text().replace("duration = 4.0", f"duration = {DURATION}")
    path = folder / "bench-60s.toml"
    path.write_text(text)
    return path


FAULTS = {   # what a campaign injects (issue 15): a sender fault, on the compiled bus; a wire fault, on the Python one
    "a 1 % drop on TendonLengths": '[[fault]]\nmessage = "TendonLengths"\nkind = "drop"\nprobability = 0.01\n',
    "bit errors on the plant's frames (1e-5 per bit)": '[[fault]]\nnode = "plant"\nkind = "bit_errors"\nrate = 1e-5\n',
}


def faulted_plan(plan: Path, fault: str) -> Path:
    """`plan` with `fault` added, beside it."""
    path = plan.with_name("bench-faulted.toml")
    path.write_text(plan.read_text().replace("[dut]", fault + "\n[dut]", 1))
    return path


def loop_us(plan_path: Path, out_dir: str) -> tuple[float, str]:
    """The loop's mean step in µs (best of 2) and where the lockstep bus ran."""
    means = []
    for _ in range(2):
        record = Run(load_plan(plan_path), RunOptions(out_dir=out_dir)).execute()
        means.append(record.timing["step_mean"] * 1e6)
    return min(means), record.timing["path"]["lockstep_bus"]


def bare_fmu_step_us() -> float:
    """The yardstick of issue 11: a bare ctypes loop over the same FMU (9 inputs set, doStep, every output read),
    bench_plant.py's, best of its repeats, measured in this run."""
    from bench_plant import bare_us, best

    return best(bare_us, 3)


class Budget:
    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    def wrap(self, owner, attribute: str, label: str) -> None:
        inner = getattr(owner, attribute)
        clock, seconds = time.perf_counter, self.seconds

        def timed(*args, **kwargs):
            started = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                seconds[label] += clock() - started

        setattr(owner, attribute, timed)


def budgeted_run(plan_path: Path, out_dir: str) -> tuple[float, dict[str, float], int]:
    run = Run(load_plan(plan_path), RunOptions(out_dir=out_dir))
    budget = Budget()

    def build_and_instrument(run: Run) -> None:
        rig = run.rig
        for owner, attribute, label in (
                (run.plant_side, "step", "plant side: commands, sensors, sensor frames, operator, SYNC"),
                (rig, "advance", "lockstep bus (timing model, delivery, recording)"),
                (run.dut, "step", "reference DUT node"),
                (run, "_observe", "rig monitor (events, diag)"),
                (run, "_record_row", "traces"),
                (run.environment, "write_inputs", "environment script"),
                (run.binding, "step", "plant FMU step (set, doStep, get)")):
            budget.wrap(owner, attribute, label)

    run.observers = (WhenBuilt(build_and_instrument),)
    started = time.perf_counter()
    record = run.execute()
    wall = time.perf_counter() - started
    return wall, dict(budget.seconds), record.step_count


def main() -> None:
    fmus.ensure_built()
    bare = bare_fmu_step_us()
    with tempfile.TemporaryDirectory() as folder:
        plan = sixty_second_plan(Path(folder))
        best = None
        for _ in range(2):
            started = time.perf_counter()
            run = Run(load_plan(plan), RunOptions(out_dir=folder))
            record = run.execute()
            wall = time.perf_counter() - started
            best = wall if best is None else min(best, wall)
        wall_budget, budget, steps = budgeted_run(plan, folder)
        faulted = {what: loop_us(faulted_plan(plan, fault), folder) for what, fault in FAULTS.items()}
        plain_loop, _ = loop_us(plan, folder)
    step_us = best / record.step_count * 1e6
    print(f"closed loop, {DURATION:g} s Tendril plan at 1 kHz (sensor chain, lockstep bus with exact timing, "
          f"reference DUT, BLF + traces): best of 2")
    print(f"  wall {best:.2f} s -> real-time factor {DURATION / best:.1f}x (target >= 30x)")
    print(f"  {step_us:.1f} us per step = {step_us / bare:.1f}x the bare FMU step ({bare:.2f} us)")
    print(f"  plant side: {'compiled' if run.plant_side.compiled else 'python: ' + run.plant_side_reason}")
    print(f"per-step budget (instrumented run, {wall_budget / steps * 1e6:.1f} us/step incl. timing overhead):")
    accounted = 0.0
    for label, seconds in sorted(budget.items(), key=lambda item: -item[1]):
        per_step = seconds / steps * 1e6
        accounted += per_step
        print(f"  {label:52s} {per_step:7.1f} us")
    print(f"  {'(runner loop itself, not in a component)':52s} {wall_budget / steps * 1e6 - accounted:7.1f} us")
    print(f"the same plan with faults, the loop's mean step (without faults: {plain_loop:.1f} us = "
          f"{plain_loop / bare:.1f}x):")
    for what, (us, bus) in faulted.items():
        print(f"  {what:52s} {us:7.1f} us = {us / bare:4.1f}x bare   (lockstep bus: {bus})")


if __name__ == "__main__":
    main()
