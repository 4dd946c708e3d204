"""Paper 1's resolution remark, as the paper makes it: one encoder class (25 µm) on both robots resolves bending
6.6× more coarsely on the Tendril (R = 5 mm) than on the OctArm (R = 33 mm), so the length velocity norm stands
further above the robot's free motion on the OctArm. Measured as each detector's separation (its smallest contact
peak ÷ its free-motion p99, `<detector>.separation`) in the two robots' static-taps plans."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness.separation import detector_separations
from harness.plan.loader import load_plan
from harness.runner import RunOptions, run_plan
from harness.scoring import Episode

PLANS = Path(__file__).resolve().parents[1] / "test_plans"


def test_the_lvn_stands_further_above_free_motion_on_the_octarm(tmp_path, built_fmus):
    separations = {}
    for robot in ("tendril", "octarm"):
        result = run_plan(load_plan(PLANS / robot / "static-taps.toml"), RunOptions(out_dir=str(tmp_path)))
        separations[robot] = {d: result.measurement(f"{d}.separation").value for d in ("lvn", "dim", "mo")}
    assert separations["octarm"]["lvn"] > 2.0 * separations["tendril"]["lvn"]
    assert separations["tendril"]["lvn"] < 1.0 < separations["octarm"]["lvn"]   # only the OctArm's separates by itself


def test_the_separation_is_the_smallest_contact_peak_over_the_free_motion_p99():
    time = np.arange(0.0, 10.0, 0.001)
    output = np.full(time.size, 0.5)
    output[(time >= 2.0) & (time < 2.05)] = 3.0
    output[(time >= 6.0) & (time < 6.05)] = 2.0
    output[time > 9.0] = np.nan                      # a dropout is no free motion
    episodes = [Episode(2.0, 2.02), Episode(6.0, 6.02)]
    traces = {"time": time, "diag.Out": output}
    assert detector_separations(traces, episodes, 0.1, {"x": "Out"}) == {"x.separation": pytest.approx(4.0)}
    assert detector_separations(traces, [], 0.1, {"x": "Out"}) == {"x.separation": None}
    assert detector_separations({**traces, "diag.Out": np.where(output == 0.5, 0.0, output)}, episodes, 0.1,
                            {"x": "Out"}) == {"x.separation": None}       # a still reading: no floor to divide by
    assert detector_separations(traces, episodes, 0.1, {"y": "Missing"}) == {"y.separation": None}
