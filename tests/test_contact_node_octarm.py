"""The same ContinuumNode on the OctArm (config.robot = "octarm"): it speaks the OctArm's CAN FD contract, holds a
bent pose by its own inverse statics (the plant's truth, never read by the node, is the oracle), counts bad sensor
frames, and its momentum observer and LP run on the measured signals."""
from __future__ import annotations

import numpy as np
import pytest

from harness.plan.loader import load_plan_data
from harness.runner import Run, RunOptions

BENDS = [0.2, -0.1, -0.15, 0.1, 0.3, 0.2]
HOLD = {
    "plan": {"name": "octarm-hold", "plant": "octarm", "duration": 5.0, "seed": 5},
    # a well-damped plant (the hanging arm's pendulum mode has zeta ~ 0.03 on the muscles alone; statics do not
    # depend on damping, and the DUT's model keeps its own B = 0), so 5 s settle the swing the step starts
    "plant": {"params": {"B_bend": 1.5}, "inputs": {f"p_cmd_{i}": 3e5 for i in range(1, 10)}},
    "operator": {"goal": "hold", "theta": BENDS, "length": [0.36, 0.37, 0.38]},
    "dut": {"node": "contact.continuum:ContinuumNode", "preset": "tuned-static", "config": {"robot": "octarm"}},
}


def test_the_node_holds_the_octarm_where_the_goal_says(tmp_path, built_fmus):
    run = Run(load_plan_data(HOLD, "inline.toml"), RunOptions(out_dir=str(tmp_path)))
    record = run.execute()
    assert record.verdict_error is None and record.safety["safety.command_timeouts"] == 0
    columns = run.traces.columns()
    final = [columns[f"truth.{name}_{j}"][-1] for j in (1, 2, 3) for name in ("s", "theta_x", "theta_y")]
    target = [0.36, 0.2, -0.1, 0.37, -0.15, 0.1, 0.38, 0.3, 0.2]
    assert final == pytest.approx(target, abs=2e-3)   # feedforward statics, settled, 25 um encoders
    assert run.dut.frames[("MuscleLengths", "ok")] >= 2990 and run.dut.frames[("MusclePressures", "ok")] >= 2990
    assert run.dut.contract_version == (1, 0)


def test_bad_octarm_sensor_frames_are_counted_and_never_become_events(tmp_path, built_fmus):
    faults = [{"message": "MuscleLengths", "kind": "corrupt", "probability": 0.03, "bits": 3},
              {"message": "MusclePressures", "kind": "drop", "probability": 0.03}]
    data = {**HOLD, "operator": {"goal": "hold", "theta": [0.0] * 6}, "fault": faults}
    run = Run(load_plan_data(data, "inline.toml"), RunOptions(out_dir=str(tmp_path)))
    record = run.execute()
    assert record.verdict_error is None
    assert run.dut.frames[("MuscleLengths", "corrupted")] > 30 and run.dut.frame_status().missing > 30
    assert record.detections == [] and run.dut.events_sent == 0
    columns = run.traces.columns()
    assert np.nanmax(columns["diag.Mo"]) < 0.5 and np.isfinite(columns["diag.Lp"]).any()


def test_an_octarm_plan_needs_no_robot_key_for_its_production_node(tmp_path, built_fmus):
    """The robot description's dut_config names the robot to its production node."""
    data = {**HOLD, "plan": {**HOLD["plan"], "duration": 0.5},
            "dut": {"node": "contact.continuum:ContinuumNode", "preset": "tuned-static"}}
    run = Run(load_plan_data(data, "inline.toml"), RunOptions(out_dir=str(tmp_path)))
    record = run.execute()
    assert run.dut.robot == "octarm" and record.safety["safety.command_timeouts"] == 0
    assert run.dut.frames[("MuscleLengths", "wrong_length")] == 0


def test_move_to_moves_the_lengths_with_the_bends():
    from contact.controller import GoalTracker

    tracker = GoalTracker(3, (0.37, 0.37, 0.37))
    tracker.update(0.0)
    tracker.move_to((0.1,) * 6, 2.0, 0.0, (0.35, 0.36, 0.39))
    halfway = tracker.update(1.0)
    assert halfway == pytest.approx((0.05,) * 6)
    assert tracker.lengths == pytest.approx((0.36, 0.365, 0.38))
    tracker.update(2.5)
    assert tracker.lengths == pytest.approx((0.35, 0.36, 0.39))
