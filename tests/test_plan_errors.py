"""Bad plans get one line naming file, key and reason, and exit 2 — never a traceback (44 cases), and the plan
schema exports as JSON Schema."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from harness.cli import main

BASE = """
[plan]
name = "bad-plan"
plant = "tendril"
duration = 2.0

[operator]
goal = "hold"
theta = [0.0, 0.0]

[[impact]]
t = 1.0
duration = 0.02
peak_force = 0.4
direction = [1.0, 0.0, 0.0]

[dut]
node = "harness.reference:ThresholdNode"
config = { contract = "tendril", message = "TendonTensions", signal = "T_1", detector = "lw", command_message = "MotorCommand", command = [0.0, 0.0, 0.0] }

[[expect]]
metric = "lw.recall"
op = ">="
value = 1.0
"""

CASES = [
    # (description, old text -> new text, the key the message must name)
    ("unknown top-level key", ("[plan]", "[plann]\nx = 1\n[plan]"), "plann"),
    ("unknown key in plan", ('duration = 2.0', 'duration = 2.0\nspeed = 3'), "plan.speed"),
    ("missing plan name", ('name = "bad-plan"', ''), "plan.name"),
    ("unknown plant", ('plant = "tendril"', 'plant = "octopus"'), "plan.plant"),
    ("duration of the wrong type", ('duration = 2.0', 'duration = "long"'), "plan.duration"),
    ("negative duration", ('duration = 2.0', 'duration = -2.0'), "plan.duration"),
    ("step out of range", ('duration = 2.0', 'duration = 2.0\nstep = 0.5'), "plan.step"),
    ("duration not a whole number of steps", ('duration = 2.0', 'duration = 2.0005'), "plan"),
    ("phase outside the step", ('duration = 2.0', 'duration = 2.0\ndut_phase = 0.002'), "plan"),
    ("negative seed", ('duration = 2.0', 'duration = 2.0\nseed = -1'), "plan.seed"),
    ("impact outside the run", ("t = 1.0", "t = 1.99"), "impact[0].t"),
    ("impact direction not a unit vector", ("direction = [1.0, 0.0, 0.0]", "direction = [2.0, 0.0, 0.0]"),
     "impact[0].direction"),
    ("impact direction with two components", ("direction = [1.0, 0.0, 0.0]", "direction = [1.0, 0.0]"),
     "impact[0].direction"),
    ("negative peak force", ("peak_force = 0.4", "peak_force = -0.4"), "impact[0].peak_force"),
    ("unknown impact profile", ("peak_force = 0.4", 'peak_force = 0.4\nprofile = "triangle"'), "impact[0].profile"),
    ("unknown impact kind", ("t = 1.0", 't = 1.0\nkind = "hammer"'), "impact[0]"),
    ("unknown obstacle kind", ("[dut]", '[[obstacle]]\nkind = "cone"\n\n[dut]'), "obstacle[0]"),
    ("more spheres than the plant has slots", ("[dut]", 3 * '[[obstacle]]\nkind = "sphere"\ncenter = [0.0, 0.0, 1.0]\nradius = 0.1\n' + '\n[dut]'), "obstacle"),
    ("unknown obstacle kind", ("[dut]", '[[obstacle]]\nkind = "cone"\n\n[dut]'), "obstacle[0]"),
    ("unknown material", ("[dut]", '[[obstacle]]\nkind = "sphere"\ncenter = [0.0, 0.0, 1.0]\nradius = 0.1\nmaterial = "cheese"\n\n[dut]'), "obstacle[0]"),
    ("material and stiffness both", ("[dut]", '[[obstacle]]\nkind = "sphere"\ncenter = [0.0, 0.0, 1.0]\nradius = 0.1\nmaterial = "wood"\nstiffness = 10.0\n\n[dut]'),
     "obstacle[0]"),
    ("the retired [[object]] table", ("[dut]", '[[object]]\nmaterial = "wood"\n\n[dut]'), "object"),
    ("a pulse at a site the robot lacks", ("direction = [1.0, 0.0, 0.0]", 'direction = [1.0, 0.0, 0.0]\n'
                                           'where = "elbow"'), "impact[0].where"),
    ("a goal the robot's contract lacks", ('goal = "hold"', 'goal = "surface_follow"'), "operator.goal"),
    ("a goal vector of the wrong length", ('theta = [0.0, 0.0]', 'theta = [0.0]'), "operator"),
    ("a goal parameter the message lacks", ('theta = [0.0, 0.0]', 'theta = [0.0, 0.0]\nspeed = 2.0'), "operator"),
    ("a goal value outside its DBC range", ('theta = [0.0, 0.0]', 'theta = [9.0, 0.0]'), "operator"),
    ("a metric nobody produces yet", ('metric = "lw.recall"', 'metric = "stiffness.estimate"'),
     "expect[0].metric"),
    ("a detector metric without a DUT", ('node = "harness.reference:ThresholdNode"', 'node = "none"'),
     "expect[0].metric"),
    ("unknown FMU parameter", ("[operator]", "[plant]\nparams = { EJ = 0.1 }\n\n[operator]"), "plant.params.EJ"),
    ("setting an FMU input as a parameter", ("[operator]", "[plant]\nparams = { u_cmd_1 = 0.1 }\n\n[operator]"),
     "plant.params.u_cmd_1"),
    ("goal without its parameters", ('theta = [0.0, 0.0]', ''), "operator"),
    ("unknown goal", ('goal = "hold"', 'goal = "dance"'), "operator.goal"),
    ("sensor fault on an unknown signal", ("[dut]", '[[fault]]\nsignal = "L_9"\nkind = "offset"\nvalue = 1.0\n'
                                                   '\n[dut]'), "fault[0].signal"),
    ("unknown sensor fault kind", ("[dut]", '[[fault]]\nsignal = "dL_1"\nkind = "melt"\n\n[dut]'), "fault[0].kind"),
    ("bus fault on an unknown message", ("[dut]", '[[fault]]\nmessage = "Telemetry"\nkind = "drop"\n\n[dut]'),
     "fault[0].message"),
    ("unknown fault parameter", ("[dut]", '[[fault]]\nmessage = "TendonLengths"\nkind = "drop"\nspeed = 1.0\n'
                                          '\n[dut]'), "fault[0].speed"),
    ("unknown metric", ('metric = "lw.recall"', 'metric = "lw.happiness"'), "expect[0].metric"),
    ("unknown detector in a metric", ('metric = "lw.recall"', 'metric = "xyz.recall"'), "expect[0].metric"),
    ("an expectation on a timing figure", ('metric = "lw.recall"', 'metric = "timing.realtime_factor"'),
     "expect[0].metric"),
    ("unknown comparison", ('op = ">="', 'op = "≈"'), "expect[0].op"),
    ("golden signal that is not a trace column", ("[dut]", '[golden]\ntrace = "x.parquet"\nsignals = ["truth.nope"]\n'
                                                           '\n[dut]'), "golden.signals"),
    ("DUT module that does not exist", ('node = "harness.reference:ThresholdNode"', 'node = "no.such:Node"'),
     "dut.node"),
    ("not valid TOML", ("[plan]", "[plan"), "not valid TOML"),
]


@pytest.mark.parametrize("description,change,key", CASES, ids=[c[0] for c in CASES])
def test_bad_plan_exits_2_naming_the_key(tmp_path, capsys, description, change, key):
    old, new = change
    assert old in BASE, description
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace(old, new, 1))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1, error
    assert str(path) in error and key in error, error
    assert "Traceback" not in error


def test_at_least_thirty_cases():
    assert len(CASES) >= 30


def test_the_base_plan_itself_is_valid(tmp_path):
    from harness.plan.loader import load_plan

    path = tmp_path / "good.toml"
    path.write_text(BASE)
    assert load_plan(path).plan.plan.name == "bad-plan"


def test_no_traceback_from_the_console_script(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace('plant = "tendril"', 'plant = "octopus"'))
    result = subprocess.run([sys.executable, "-m", "harness.cli", "run", str(path)], capture_output=True, text=True)
    assert result.returncode == 2 and "Traceback" not in result.stderr and "plan.plant" in result.stderr


def test_plan_schema_is_json_schema(capsys):
    assert main(["plan", "schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["title"].endswith("test plan") and "plan" in schema["properties"]
    assert set(schema["required"]) == {"plan"}
