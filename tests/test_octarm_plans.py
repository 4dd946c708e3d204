"""The OctArm presets against schedules their plans do not contain: the static taps, the hand pushes and the moving
taps of test_plans/octarm/ regenerated with other seeds (other directions, forces, durations and times in the same
ranges), so the tuned thresholds are shown to hold beyond the committed plans."""
from __future__ import annotations

import math
import random

import pytest

from harness.plan.loader import load_plan_data
from harness.runner import RunOptions, run_plan

PRESSURISED = {f"p_cmd_{i}": 3e5 for i in range(1, 10)}
NODE = {"node": "contact.continuum:ContinuumNode", "config": {"robot": "octarm"}}


def _lateral(rng: random.Random) -> list[float]:
    angle = rng.uniform(0.0, 2.0 * math.pi)
    return [math.cos(angle), math.sin(angle), 0.0]


def static_plan(seed: int) -> dict:
    rng = random.Random(seed)
    forces = sorted(rng.uniform(8.0, 20.0) for _ in range(5))
    impacts = [{"t": 3.0 + 4.0 * k + rng.uniform(-0.5, 0.5), "duration": 0.02, "peak_force": force,
                "direction": _lateral(rng)} for k, force in enumerate(forces)]
    return {"plan": {"name": f"octarm-static-{seed}", "plant": "octarm", "duration": 23.0, "seed": seed},
            "plant": {"inputs": PRESSURISED}, "operator": {"goal": "hold", "theta": [0.0] * 6},
            "impact": impacts, "dut": {**NODE, "preset": "tuned-static"}}


def pushes_plan(seed: int) -> dict:
    """Pushes like static-pushes.toml's (50-150 ms, 8-20 N, growing), drawn in another order."""
    rng = random.Random(seed)
    forces = sorted(rng.uniform(8.0, 20.0) for _ in range(5))
    impacts = [{"t": 3.0 + 4.0 * k + rng.uniform(-0.5, 0.5), "duration": rng.uniform(0.05, 0.15),
                "peak_force": force, "direction": _lateral(rng)} for k, force in enumerate(forces)]
    return {"plan": {"name": f"octarm-pushes-{seed}", "plant": "octarm", "duration": 23.0, "seed": seed},
            "plant": {"inputs": PRESSURISED}, "operator": {"goal": "hold", "theta": [0.0] * 6},
            "impact": impacts, "dut": {**NODE, "preset": "tuned-static"}}


def moving_plan(seed: int) -> dict:
    rng = random.Random(seed)
    impacts, t = [], 4.0
    while t < 22.0:
        impacts.append({"t": t, "duration": 0.02, "peak_force": rng.uniform(6.0, 12.0), "direction": _lateral(rng)})
        t += rng.uniform(2.5, 3.5)
    return {"plan": {"name": f"octarm-moving-{seed}", "plant": "octarm", "duration": 24.0, "seed": seed},
            "plant": {"inputs": PRESSURISED},
            "operator": {"goal": "circumnutation", "bend": 0.6, "period": 4.0, "direction": "clockwise"},
            "impact": impacts, "dut": {**NODE, "preset": "tuned-moving"}}


@pytest.mark.parametrize("make, detectors", [(static_plan, ("dim", "lvn", "mo")), (moving_plan, ("dim", "mo"))],
                         ids=["static", "moving"])
def test_the_tuned_presets_find_every_tap_of_another_schedule(make, detectors, tmp_path, built_fmus):
    result = run_plan(load_plan_data(make(21), "generated.toml"), RunOptions(out_dir=str(tmp_path)))
    for detector in detectors:
        assert result.measurement(f"{detector}.recall").value == 1.0, detector
        assert result.measurement(f"{detector}.false_alarms").value == 0, detector


def test_the_lp_finds_hand_pushes_and_only_the_momentum_observer_tells_them_from_the_swing(tmp_path, built_fmus):
    """Paper 1's static LP on pushes of another schedule: most are found; the swing each push leaves reaches the
    LP's (and the LVN's) contact level, and only the MO, which models that swing, separates them."""
    result = run_plan(load_plan_data(pushes_plan(22), "generated.toml"), RunOptions(out_dir=str(tmp_path)))
    value = {m.name: m.value for m in result.measurements}
    assert value["lp.recall"] >= 0.8
    assert value["dim.recall"] == value["lvn.recall"] == value["mo.recall"] == 1.0
    assert value["mo.false_alarms"] == 0 and value["mo.separation"] > 2.0
    assert value["lp.separation"] < 1.0 and value["lvn.separation"] < 1.0
