"""Taps 1 s apart (issue 12, item 4): the presets without a dead time find every tap of schedules and poses their
plans (test_plans/*/close-taps.toml) do not contain — each tap lands in the free swing of the last, and the
momentum observer, which models that swing, tells them apart on both robots."""
from __future__ import annotations

import math
import random

import pytest

from harness.plan.loader import load_plan_data
from harness.runner import RunOptions, run_plan

NODE = "contact.continuum:ContinuumNode"


def _taps(rng: random.Random, start: float, forces: tuple[float, float]) -> list[dict]:
    taps, t = [], start
    while t < 14.0:
        angle = rng.uniform(0.0, 2.0 * math.pi)
        taps.append({"t": t, "duration": 0.02, "peak_force": rng.uniform(*forces),
                     "direction": [math.cos(angle), math.sin(angle), 0.0]})
        t += rng.uniform(1.0, 1.5)
    return taps


def tendril_plan(seed: int, theta: list[float]) -> dict:
    return {"plan": {"name": f"tendril-close-{seed}", "plant": "tendril", "duration": 15.0, "seed": seed},
            "operator": {"goal": "hold", "theta": theta}, "impact": _taps(random.Random(seed), 1.0, (0.3, 0.8)),
            "dut": {"node": NODE, "preset": "tuned-static"}}


def octarm_plan(seed: int, theta: list[float]) -> dict:
    return {"plan": {"name": f"octarm-close-{seed}", "plant": "octarm", "duration": 15.0, "seed": seed},
            "plant": {"inputs": {f"p_cmd_{i}": 3e5 for i in range(1, 10)}},
            "operator": {"goal": "hold", "theta": theta}, "impact": _taps(random.Random(seed), 2.0, (8.0, 20.0)),
            "dut": {"node": NODE, "preset": "tuned-static"}}


@pytest.mark.parametrize("make, seed, theta", [
    (tendril_plan, 31, [0.0, 0.0]), (tendril_plan, 32, [0.3, 0.2]), (tendril_plan, 33, [-0.4, 0.1]),
    (octarm_plan, 34, [0.1, 0.0, -0.1, 0.1, 0.2, 0.1]),
], ids=["tendril-straight", "tendril-bent", "tendril-bent-2", "octarm-bent"])
def test_the_momentum_observer_finds_taps_1_s_apart_without_a_dead_time(make, seed, theta, tmp_path, built_fmus):
    loaded = load_plan_data(make(seed, theta), "generated.toml")
    assert loaded.plan.dut.preset and len(loaded.plan.impact) >= 8
    result = run_plan(loaded, RunOptions(out_dir=str(tmp_path)))
    assert result.measurement("mo.recall").value == 1.0
    assert result.measurement("mo.false_alarms").value == 0


def test_no_preset_of_any_robot_has_a_dead_time():
    """Issue 12, item 4: every preset finds taps 1 s apart by what it measures, not by sitting out the swing."""
    import tomllib

    from contact.presets import MODEL_TYPES, load_preset, preset_file

    for robot in MODEL_TYPES:
        for name in tomllib.loads(preset_file(robot).read_text())["presets"]:
            assert load_preset(robot, name).settings.event_spacing == 0.0, (robot, name)
