"""Real-time pacing (issue 16): step lateness at 1 kHz of the Tendril against its DUT as its own process over the hub
(both started with --realtime, as the rig's printed command asks), against a bare Python sleep-and-spin loop with the
same pacer and the same process settings, measured in the same run in alternating rounds so that the host's drift
falls on both; and the SYNC → command latency over the hub on the wire. Targets: the rig adds ≤ 20 µs to the bare
loop's p99 and has no more late steps (> 1 ms) than it. Prints figures; asserts nothing.

    .venv/bin/python bench/bench_realtime.py            # 10 minutes of each, in 5 rounds (20 minutes)
    .venv/bin/python bench/bench_realtime.py --minutes 1 --rounds 2
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from buscontract.rtprocess import PIN_LAST, RIG_PRIORITY, RealtimeProcess
from harness.plan.loader import load_plan
from harness.realtime import bare_loop, lateness_summary
from harness.runner import RunOptions, run_plan

STEP_NS = 1_000_000
PLAN = """[plan]
name = "bench-realtime"
plant = "tendril"
mode = "realtime"
duration = {duration}
seed = 41

[operator]
goal = "circumnutation"
bend = 0.6
period = 4.0

{impacts}
[safety]
on_watchdog = "continue"     # a late DUT's watchdog trip does not cut a round short: both loops run as long

[dut]
node = "contact.continuum:ContinuumNode"
preset = "tuned-moving"
"""


def plan_file(folder: Path, seconds: float) -> Path:
    taps = "\n".join(f"[[impact]]\nt = {t:.1f}\nduration = 0.02\npeak_force = 0.6\ndirection = [1.0, 0.0, 0.0]\n"
                     for t in np.arange(5.0, seconds - 1.0, 5.0))
    path = folder / "bench-realtime.toml"
    path.write_text(PLAN.format(duration=f"{seconds:.1f}", impacts=taps))
    return path


def start_hub() -> tuple[subprocess.Popen, str]:
    hub = subprocess.Popen([sys.executable, "-m", "harness.cli", "bus", "hub", "--port", "0", "--realtime"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = hub.stdout.readline()
    return hub, f"hub:127.0.0.1:{int(line.rsplit(':', 1)[1])}"


def bare_round(seconds: float) -> np.ndarray:
    with RealtimeProcess(PIN_LAST, RIG_PRIORITY):
        return bare_loop(STEP_NS, round(seconds * 1e9 / STEP_NS)).lateness_ns


def rig_round(plan: Path, bus: str) -> tuple[np.ndarray, dict]:
    result = run_plan(load_plan(plan), RunOptions(bus=bus, dut="external", realtime=True, heartbeat_timeout=30.0))
    if result.verdict == "error":
        raise SystemExit(f"the rig's round ended in error: {result.reason}")
    return result.timing


def row(name: str, summary: dict) -> str:
    return (f"{name:28s} p50 {summary['lateness_p50'] * 1e6:8.2f} µs  p99 {summary['lateness_p99'] * 1e6:8.2f} µs  "
            f"max {summary['lateness_max'] * 1e3:7.3f} ms  late {summary['late_steps']:5d} "
            f"({summary['late_step_fraction'] * 100:.3f} %)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="of each loop, over all rounds (default 10)")
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds (default 5)")
    args = parser.parse_args()
    seconds = args.minutes * 60.0 / args.rounds
    hub, bus = start_hub()
    dut = subprocess.Popen([sys.executable, "-m", "contact.continuum", "--bus", bus, "--preset", "tuned-moving",
                            "--realtime", "--runs", str(args.rounds), "--idle-timeout", "2",
                            "--join-timeout", str(3 * args.minutes * 60 + 60)],
                           stderr=subprocess.DEVNULL)
    bare, rig, answers = [], [], []
    try:
        with tempfile.TemporaryDirectory() as folder:
            plan = plan_file(Path(folder), seconds)
            for k in range(args.rounds):
                bare.append(bare_round(seconds))
                timing = rig_round(plan, bus)
                rig.append(timing)
                answers.append((timing.get("sync_command_latency_p50"), timing.get("sync_command_latency_p99")))
                print(row(f"round {k + 1}: bare loop", lateness_summary(bare[-1], STEP_NS)))
                print(row(f"round {k + 1}: rig + DUT over hub", timing) +
                      f"  SYNC→command p50 {timing['sync_command_latency_p50'] * 1e6:.0f} µs"
                      f" p99 {timing['sync_command_latency_p99'] * 1e6:.0f} µs", flush=True)
                print(f"{'':28s} step work p50 {timing['step_work_p50'] * 1e6:.0f} µs p99 "
                      f"{timing['step_work_p99'] * 1e6:.0f} µs max {timing['step_work_max'] * 1e3:.3f} ms; late "
                      f"steps the rig's (its work overran on the CPU) {timing['late_steps_rig']}, the host's "
                      f"{timing['late_steps_host']}", flush=True)
    finally:
        for process in (dut, hub):
            process.kill()
            process.wait()
    pooled = lateness_summary(np.concatenate(bare), STEP_NS)
    print()
    print(row(f"bare loop, {args.minutes:g} min", pooled))
    p99s = [t["lateness_p99"] for t in rig]
    late = sum(t["late_steps"] for t in rig)
    print(f"{'rig + DUT over hub':28s} p99 per round {', '.join(f'{p * 1e6:.2f}' for p in p99s)} µs; "
          f"late {late} (bare {pooled['late_steps']}); max {max(t['lateness_max'] for t in rig) * 1e3:.3f} ms")
    print(f"rig p99 − bare p99: {(max(p99s) - pooled['lateness_p99']) * 1e6:+.2f} µs (the worst round; target ≤ 20)")
    own = sum(t["late_steps_rig"] for t in rig)
    print(f"the rig's late steps: {own} after its own work overran on the CPU, {late - own} the host's (a wake-up, "
          f"a spin or the work delayed, as all of the bare loop's); its step work p99 "
          f"{max(t['step_work_p99'] for t in rig) * 1e6:.0f} µs (worst round), max "
          f"{max(t['step_work_max'] for t in rig) * 1e3:.3f} ms")
    print(f"SYNC → command over the hub: p50 {np.median([a[0] for a in answers]) * 1e6:.0f} µs, "
          f"p99 {max(a[1] for a in answers) * 1e6:.0f} µs (the worst round)")
    settings = rig[-1].get("realtime", {})
    print(f"settings in effect: {settings}")


if __name__ == "__main__":
    main()
