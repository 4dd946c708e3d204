"""The pytest plugin as users meet it: plans collected from test_plans/ as items with their tags as markers, slow
plans skipped unless asked for, unmet expectations as failures, a run in error as a pytest error, and the `plant`,
`can_bus` and `dut` fixtures."""
from __future__ import annotations

from pathlib import Path

import can

pytest_plugins = ["pytester"]

STATIC = (Path(__file__).resolve().parents[1] / "test_plans" / "tendril" / "static-taps-reference.toml").read_text()


def write_plan(pytester, name: str, text: str) -> None:
    folder = pytester.path / "test_plans"
    folder.mkdir(exist_ok=True)
    (folder / f"{name}.toml").write_text(text)


def test_plans_are_items_with_verdicts(pytester):
    write_plan(pytester, "passing", STATIC)
    write_plan(pytester, "failing", STATIC.replace('name = "tendril-static-taps-reference"', 'name = "failing"')
               .replace("threshold = 5e-5", "threshold = 1.0"))   # a DUT that never fires
    write_plan(pytester, "slow", STATIC.replace('name = "tendril-static-taps-reference"', 'name = "slow-one"')
               .replace('tags = ["regression", "reference"]', 'tags = ["slow"]'))
    # a run that ends in error (a bad plan no longer gets that far: the loader refuses it): a DUT that crashes
    pytester.makepyfile(crashing_dut="class Node:\n    def __init__(self, bus, diag, preset, config):\n        pass\n"
                                     "    def step(self, now_ns):\n        raise RuntimeError('the DUT crashed')\n")
    pytester.syspathinsert()
    write_plan(pytester, "broken", STATIC.replace('name = "tendril-static-taps-reference"', 'name = "broken"')
               .replace('node = "harness.reference:ThresholdNode"', 'node = "crashing_dut:Node"')
               .replace("config = {", "# config = {"))
    result = pytester.runpytest("test_plans", "-p", "no:cacheprovider", "-rA")
    result.assert_outcomes(passed=1, failed=1, skipped=1, errors=1)
    result.stdout.re_match_lines([r".*lvn_raw.recall = 0 .*REQ-RIG-01.*"])
    result.stdout.re_match_lines([r".*the run ended in error: .*RuntimeError: the DUT crashed.*"])
    selected = pytester.runpytest("test_plans", "-p", "no:cacheprovider", "-m", "not reference")
    selected.assert_outcomes(skipped=1, deselected=3)
    with_slow = pytester.runpytest("test_plans/slow.toml", "-p", "no:cacheprovider", "--run-slow")
    with_slow.assert_outcomes(passed=1)


def test_plant_can_bus_and_dut_fixtures(plant, can_bus, dut):
    tendril = plant("Tendril")
    tendril.set_parameters({"g_z": 0.0})
    tendril.initialize()
    assert tendril.get("tip_z") == 0.931
    node = dut("harness.reference:ThresholdNode", config={
        "contract": "tendril", "message": "TendonTensions", "signal": "T_1", "detector": "lw",
        "command_message": "MotorCommand", "command": [0.0, 0.0, 0.0], "threshold": 2.0})
    probe = can_bus.attach("probe")
    can_bus.advance(0)
    node.step(500_000)
    can_bus.advance(1_000_000)
    assert {m.arbitration_id for m in probe.drain()} == {0x100}   # a command, no heartbeat before any SYNC
    assert isinstance(probe, can.BusABC)
