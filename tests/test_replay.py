"""A run's CAN log replayed in lockstep against the plan's DUT node (harness.replay): a lockstep run replays with no
difference at all (the replay feeds the node what the in-process DUT drained, step by step, in the order it got
it), and a DUT that decides otherwise on the same frames — here its own node with another threshold — shows
every event it adds or loses and exits 1."""
from __future__ import annotations

import argparse
import json

from harness.plan.loader import load_plan_data
from harness.replay import main, replay_run
from harness.runner import RunOptions, run_plan
from harness.outputs.sinks import write_outputs

PLAN = {"plan": {"name": "replayed", "plant": "tendril", "duration": 2.0, "seed": 8},
        "operator": {"goal": "circumnutation", "bend": 0.6, "period": 2.0},
        "impact": [{"t": 1.2, "duration": 0.02, "peak_force": 0.8, "direction": [0.0, 1.0, 0.0]}],
        "dut": {"node": "contact.continuum:ContinuumNode", "preset": "tuned-moving"}}


def test_a_lockstep_run_replays_without_a_difference_and_another_dut_shows_its_own(tmp_path, capsys):
    loaded = load_plan_data(PLAN, "inline.json", json.dumps(PLAN))      # the run keeps it: plan.json
    folder = write_outputs(run_plan(loaded, RunOptions(out_dir=str(tmp_path))), tmp_path)
    same = replay_run(folder, loaded)
    assert same.steps == 2000 and same.command_steps == 1999 and same.realtime_events >= 1
    assert same.differences == 0 and same.lockstep_events == same.realtime_events
    assert main(argparse.Namespace(run=str(folder), out=None)) == 0
    keener = load_plan_data({**PLAN, "dut": {**PLAN["dut"], "config": {"thresholds": {"dim": 0.05}}}}, "inline.toml")
    other = replay_run(folder, keener)
    assert other.lockstep_events > other.realtime_events             # a lower DIM threshold detects more, and sooner
    assert {e["detector"] for e in other.only_lockstep + other.only_realtime} == {"dim"}
    assert other.command_steps_differing == 0                         # tap mode is off: detections steer nothing
