"""The continuum DUT node, for each robot. The Tendril: µs per step of ContinuumNode (decode + E2E checks, estimation, five detectors, events,
goal tracking, inverse statics, command, diagnostics, heartbeat), measured in place in a closed-loop run, and the
closed loop's real-time factor with this node, where the node's time goes (each stage's method timed in place;
the timing wrappers themselves add 10–16 µs to the whole step), and the node alone, replaying the frames it received in
that run from the run's own bus log with nothing else running between its steps. The OctArm: the node's µs per
sample and the closed loop's in a held run with taps (every detector, diag on). The arm: ArmNode's µs per sample in
paper 2's wood experiment (test_plans/arm/material-wood.toml), and its momentum observer's share measured alone.
Prints figures; asserts nothing."""
from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path

from harness import fmus
from harness.plan.loader import load_plan, load_plan_data
from harness.bus.recorder import read_log
from harness.runner import Run, RunOptions, WhenBuilt, run_plan

PLAN = Path(__file__).resolve().parents[1] / "test_plans" / "tendril" / "moving-taps.toml"
ARM_PLAN = Path(__file__).resolve().parents[1] / "test_plans" / "arm" / "material-wood.toml"
OCTARM_PLAN = {
    "plan": {"name": "octarm-node-bench", "plant": "octarm", "duration": 10.0, "seed": 1},
    "plant": {"inputs": {f"p_cmd_{i}": 3e5 for i in range(1, 10)}},
    "operator": {"goal": "hold", "theta": [0.0, 0.0, 0.1, 0.0, 0.2, 0.1]},
    "impact": [{"t": 2.0 + 2.0 * k, "duration": 0.02, "peak_force": 8.0, "direction": [1.0, 0.0, 0.0]}
               for k in range(4)],
    "dut": {"node": "contact.continuum:ContinuumNode", "preset": "tuned-static", "config": {"robot": "octarm"}},
}


REPEATS = 3     # this host's timing varies by ±20 % from run to run: report the best and the median


def timed_run(loaded=None) -> tuple[float, float, float]:
    """One closed-loop run: (node s per sample, loop s per step, simulated s per wall s)."""
    run = Run(loaded or load_plan(PLAN), RunOptions())
    spent = [0.0]

    def build_and_time(run: Run) -> None:
        step = run.dut.step

        def timed(now_ns: int) -> None:
            started = time.perf_counter()
            step(now_ns)
            spent[0] += time.perf_counter() - started

        run.dut.step = timed

    run.observers = (WhenBuilt(build_and_time),)
    started = time.perf_counter()
    record = run.execute()
    wall = time.perf_counter() - started
    return spent[0] / record.step_count, wall / record.step_count, record.duration / wall


STAGES = (  # (label, path from the node to the object, method)
    ("frames in: SYNC + sensor frames, E2E checks, decodes", "", "_receive"),
    ("sensing: estimation + five detectors + event logic", "bank", "update"),
    ("  of which estimation: θ, low-pass, rates, J_θ", "bank.estimator", "update"),
    ("goal tracking", "tracker", "update"),
    ("inverse statics", "drive.statics", "motor_positions"),
    ("command: statics + E2E encode + send", "", "_command"),
    ("diagnostics frame (CAN FD)", "", "_send_diag"),
    ("reports: events, map, mode, version, diag, heartbeat", "", "_report"),
)


def stage_budget() -> tuple[dict[str, float], float]:
    """µs per sample of each stage of one closed-loop run, and the whole step."""
    run = Run(load_plan(PLAN), RunOptions())
    spent: dict[str, float] = defaultdict(float)

    def wrap(owner, method: str, label: str) -> None:
        inner = getattr(owner, method)
        clock = time.perf_counter

        def timed(*args):
            started = clock()
            result = inner(*args)
            spent[label] += clock() - started
            return result

        setattr(owner, method, timed)

    def build_and_wrap(run: Run) -> None:
        node = run.dut
        for label, path, method in STAGES:
            owner = node
            for part in filter(None, path.split(".")):
                owner = getattr(owner, part)
            wrap(owner, method, label)
        wrap(node, "step", "whole step")

    run.observers = (WhenBuilt(build_and_wrap),)
    record = run.execute()
    per_sample = {label: seconds / record.step_count * 1e6 for label, seconds in spent.items()}
    return per_sample, per_sample.pop("whole step")


class ReplayedBus:
    """What the node's bus delivered at each SYNC, from a recorded log; what the node sends is dropped."""

    def __init__(self, steps: list[list]):
        self._steps = iter(steps)

    def drain(self) -> list:
        return next(self._steps, [])

    def send(self, message, timeout=None) -> None:
        pass


def received_per_step(log_path: Path, sync_id: int, sent_ids: set[int]) -> list[list]:
    """The main-bus frames of a log grouped by SYNC (frames before the first SYNC join the first step)."""
    steps: list[list] = [[]]
    for message in read_log(log_path):
        if message.channel not in (None, 1, "1") or message.arbitration_id in sent_ids:
            continue
        if message.arbitration_id == sync_id and steps[-1] and any(m.arbitration_id == sync_id for m in steps[-1]):
            steps.append([])
        steps[-1].append(message)
    return steps


def node_alone(out_dir: Path) -> float:
    """µs per sample of the node stepping through the run's recorded frames back to back."""
    from buscontract.codec import codecs_for
    from contact.continuum import ContinuumNode

    loaded = load_plan(PLAN)
    result = run_plan(loaded, RunOptions(out_dir=str(out_dir)))
    codecs = codecs_for("tendril")
    sent = {codecs[name].frame_id for name in ("MotorCommand", "TensionCommand", "Heartbeat", "ControllerMode",
                                                "Version", "ContactEvent", "ContactEventValue", "ObstacleMapEntry",
                                                "SensorFrameStatus")}
    steps = received_per_step(Path(result.artifacts["can_log"]), codecs["Sync"].frame_id, sent)
    node = ContinuumNode(ReplayedBus(steps), ReplayedBus([]), loaded.plan.dut.preset, loaded.plan.dut.config)
    started = time.perf_counter()
    for _ in range(len(steps)):
        node.step(0)
    return (time.perf_counter() - started) / len(steps) * 1e6


def main() -> None:
    fmus.ensure_built()
    from bench_plant import bare_us, best

    bare = best(bare_us, 3)
    runs = sorted(timed_run() for _ in range(REPEATS))
    node = sorted(r[0] for r in runs)
    loop = sorted(r[1] for r in runs)
    factor = sorted(r[2] for r in runs)
    print(f"ContinuumNode in the moving-taps plan (tuned-moving, diag on), best / median of {REPEATS} runs:")
    print(f"  node: {node[0] * 1e6:.1f} / {node[REPEATS // 2] * 1e6:.1f} us per sample (target <= 50 us)")
    print(f"  closed loop with this node: {factor[-1]:.1f}x / {factor[REPEATS // 2]:.1f}x real time (target >= 10x), "
          f"{loop[0] * 1e6:.0f} / {loop[REPEATS // 2] * 1e6:.0f} us per step")
    print(f"  = {loop[0] * 1e6 / bare:.1f}x / {loop[REPEATS // 2] * 1e6 / bare:.1f}x the bare FMU step "
          f"({bare:.2f} us; target <= 12x)")
    stages, whole = stage_budget()
    print("  where the node's time goes (one run, stages nest as listed):")
    for label, _, _ in STAGES:
        print(f"    {label:55s} {stages[label]:6.1f} us")
    print(f"    {'whole step (with the wrappers)':55s} {whole:6.1f} us")
    import tempfile
    with tempfile.TemporaryDirectory() as out:
        alone = node_alone(Path(out))
    print(f"  the node alone, replaying the run's received frames back to back: {alone:.1f} us per sample")
    octarm_bare = best(bare_us, 3, "OctArm")
    runs = sorted(timed_run(load_plan_data(OCTARM_PLAN, "bench_node.py")) for _ in range(REPEATS))
    node, loop, factor = (sorted(r[k] for r in runs) for k in range(3))
    print(f"ContinuumNode on the OctArm (held, taps, tuned-static: lp, lvn, lvn_raw, dim, mo; diag on), best / median "
          f"of {REPEATS} runs:")
    print(f"  node: {node[0] * 1e6:.1f} / {node[REPEATS // 2] * 1e6:.1f} us per sample")
    print(f"  closed loop: {factor[-1]:.1f}x / {factor[REPEATS // 2]:.1f}x real time, {loop[0] * 1e6:.0f} / "
          f"{loop[REPEATS // 2] * 1e6:.0f} us per step = {loop[0] * 1e6 / octarm_bare:.1f}x the bare OctArm FMU step "
          f"({octarm_bare:.1f} us)")

    arm_bare = best(bare_us, 3, "Arm")
    runs = sorted(timed_run(load_plan(ARM_PLAN)) for _ in range(REPEATS))
    node, loop, factor = (sorted(r[k] for r in runs) for k in range(3))
    print(f"ArmNode in paper 2's wood experiment (paper2: the torque test; skin, force, stiffness, admittance; diag "
          f"on), best / median of {REPEATS} runs:")
    print(f"  node: {node[0] * 1e6:.1f} / {node[REPEATS // 2] * 1e6:.1f} us per sample (target <= 100 us)")
    print(f"  closed loop: {factor[-1]:.1f}x / {factor[REPEATS // 2]:.1f}x real time, {loop[0] * 1e6:.0f} / "
          f"{loop[REPEATS // 2] * 1e6:.0f} us per step = {loop[0] * 1e6 / arm_bare:.1f}x the bare Arm FMU step "
          f"({arm_bare:.1f} us)")
    print(f"  the flexible-joint momentum observer alone (p, C^T q', g at one sample): {observer_us():.1f} us")


def observer_us(samples: int = 2000) -> float:
    """µs of the arm's momentum observer terms at one sample, in Python (what adding `mo` to a preset costs)."""
    from contact.arm_model import ArmKinematics
    from contact.presets import load_preset

    kinematics = ArmKinematics(load_preset("arm", "paper2").model)
    q, rate = [0.3, 0.2, -0.3, 1.0], [0.1, -0.05, 0.02, 0.1]
    started = time.perf_counter()
    for _ in range(samples):
        kinematics.momentum_terms(q, rate)
    return (time.perf_counter() - started) / samples * 1e6


if __name__ == "__main__":
    main()
