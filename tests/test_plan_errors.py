"""Bad plans get one line naming file, key and reason, and exit 2 — never a traceback (44 cases, and the issue-10
regression table: every broken plan measured reaching the run, accepted or crashing the loader), and the plan
schema exports as JSON Schema."""
from __future__ import annotations

import json
import os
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
    ("a sphere placed twice", ("[dut]", '[[obstacle]]\nkind = "sphere"\ncenter = [0.0, 0.0, 1.0]\nradius = 0.1\npath = [[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.9]]\n\n[dut]'),
     "obstacle[0]"),
    ("a sphere placed nowhere", ("[dut]", '[[obstacle]]\nkind = "sphere"\nradius = 0.1\n\n[dut]'), "obstacle[0]"),
    ("a sphere path going back in time", ("[dut]", '[[obstacle]]\nkind = "sphere"\nradius = 0.1\npath = [[1.0, 0.0, 0.0, 1.0], [0.5, 0.0, 0.0, 0.9]]\n\n[dut]'),
     "obstacle[0].path"),
    ("a sphere path point without z", ("[dut]", '[[obstacle]]\nkind = "sphere"\nradius = 0.1\npath = [[0.0, 0.0, 1.0], [0.5, 0.0, 0.9]]\n\n[dut]'),
     "obstacle[0].path"),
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
    ("a start input the DUT does not command", ("[operator]", "[plant]\ninputs = { pulse_1_peak = 1.0 }\n\n[operator]"),
     "plant.inputs.pulse_1_peak"),
    ("a start input that is no input", ("[operator]", "[plant]\ninputs = { EI = 0.1 }\n\n[operator]"),
     "plant.inputs.EI"),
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


def _fault(body: str) -> tuple[str, str]:
    return "[dut]", f"[[fault]]\n{body}\n\n[dut]"


def _params(body: str) -> tuple[str, str]:
    return "[operator]", f"[plant]\nparams = {{ {body} }}\n\n[operator]"


def _config(extra: str) -> tuple[str, str]:
    return 'command = [0.0, 0.0, 0.0] }', f'command = [0.0, 0.0, 0.0], {extra} }}'


PULSE = "t = 1.0\nduration = 0.02\npeak_force = 0.4\ndirection = [1.0, 0.0, 0.0]"
#: Issue 10, measured on the landed code: broken plans that reached the run and ended with exit 3, plans accepted
#: that should not be, and misleading messages. Each is now refused at load: exit 2, one line naming the key (and,
#: where the old message misled, what the reason must say).
MEASURED = [
    # (description, old text -> new text, key, a fragment the reason must hold or None)
    ("drop probability 2", _fault('message = "TendonLengths"\nkind = "drop"\nprobability = 2.0'),
     "fault[0].probability", "[0, 1]"),
    ("drop probability -0.5", _fault('message = "TendonLengths"\nkind = "drop"\nprobability = -0.5'),
     "fault[0].probability", "[0, 1]"),
    ("drop probability inf", _fault('message = "TendonLengths"\nkind = "drop"\nprobability = inf'),
     "fault[0].probability", "not a finite number"),
    ("drop probability nan (was reported as a range error)",
     _fault('message = "TendonLengths"\nkind = "drop"\nprobability = nan'), "fault[0].probability",
     "not a finite number"),
    ("negative bus delay", _fault('message = "TendonLengths"\nkind = "delay"\ndelay = -0.1'), "fault[0].delay",
     "negative"),
    ("bit-error rate 5", _fault('message = "TendonLengths"\nkind = "bit_errors"\nrate = 5.0'), "fault[0].rate",
     "[0, 1]"),
    ("resolution 0", _fault('signal = "dL_1"\nkind = "resolution"\nstep = 0.0'), "fault[0].step", "positive"),
    ("negative resolution", _fault('signal = "dL_1"\nkind = "resolution"\nstep = -1e-4'), "fault[0].step",
     "positive"),
    ("resolution nan (was reported as a range error)", _fault('signal = "dL_1"\nkind = "resolution"\nstep = nan'),
     "fault[0].step", "not a finite number"),
    ("NaN sensor offset", _fault('signal = "dL_1"\nkind = "offset"\nvalue = nan'), "fault[0].value",
     "not a finite number"),
    ("NaN noise sigma", _fault('signal = "dL_1"\nkind = "noise"\nsigma = nan'), "fault[0].sigma",
     "not a finite number"),
    ("babbling id beyond 11 bits", _fault('node = "babbler"\nkind = "babbling"\nid = 4096'), "fault[0].id",
     "[0, 2047]"),
    ("babbling length beyond a classic frame", _fault('node = "babbler"\nkind = "babbling"\nlength = 9'),
     "fault[0].length", "[0, 8]"),
    ("babbling on a message", _fault('message = "TendonLengths"\nkind = "babbling"'), "fault[0].message", None),
    ("trajectory setpoints [[1.0]]", ('goal = "hold"\ntheta = [0.0, 0.0]', 'goal = "trajectory"\nsetpoints = [[1.0]]'),
     "operator", None),
    ("decreasing trajectory times", ('goal = "hold"\ntheta = [0.0, 0.0]',
                                     'goal = "trajectory"\nsetpoints = [[1.0, 0.0, 0.0], [0.5, 0.1, 0.1]]'),
     "operator", "increase"),
    ("DUT config: threshold of the wrong type", _config('threshold = "x"'), "dut.config", "threshold"),
    ("DUT config: refractory of the wrong type", _config('refractory = "long"'), "dut.config", "refractory"),
    ("DUT config: a signal that is a number", ('signal = "T_1"', "signal = 5"), "dut.config", "signal"),
    ("DUT config: a command of the wrong length", ("command = [0.0, 0.0, 0.0]", "command = [0.0, 0.0]"),
     "dut.config", "command"),
    ("DUT config: a command of the wrong type", ("command = [0.0, 0.0, 0.0]", 'command = "stop"'), "dut.config",
     "command"),
    ("DUT config: NaN threshold", _config("threshold = nan"), "dut.config", "finite"),
    ("plant EI negative (the FMU refuses it)", _params("EI = -1.0"), "plant.params", "EI"),
    ("plant s zero (the FMU refuses it)", _params("s = 0.0"), "plant.params", "s must be positive"),
    ("plant B negative (outside the FMU's declared range)", _params("B = -1.0"), "plant.params.B",
     "outside the range [0, inf] N.m.s/rad that the Tendril FMU declares for B"),
    ("plant m_tip zero (the FMU refuses it)", _params("m_tip = 0.0"), "plant.params", "m_tip must be positive"),
    ("plant R negative (outside the FMU's declared range)", _params("R = -0.005"), "plant.params.R",
     "outside the range [0, inf] m"),
    ("plant tau_m zero (the FMU refuses it)", _params("tau_m = 0.0"), "plant.params", "tau_m must be positive"),
    ("plant EI zero (the FMU refuses it)", _params("EI = 0.0"), "plant.params", "EI must be positive"),
    ("plant T_max negative (outside the FMU's declared range)", _params("T_max = -1.0"), "plant.params.T_max",
     "outside the range [0, inf] N"),
    ("plant EI inf", _params("EI = inf"), "plant.params.EI", "finite"),
    ("inf peak force", ("peak_force = 0.4", "peak_force = inf"), "impact[0].peak_force", "finite"),
    ("inf plate stiffness", (PULSE, 'kind = "plate"\nnormal = [1.0, 0.0, 0.0]\npath = [[0.5, -0.06], [1.0, 0.003]]\n'
                                    'stiffness = inf'), "impact[0].stiffness", "finite"),
    ("a tap the FMU cannot integrate (fuzz: 8e299 N blew the Tendril up mid-run)",
     ("peak_force = 0.4", "peak_force = 8e299"), "impact[0].peak_force",
     "outside the range [0, 20] N that the Tendril FMU declares for pulse_1_peak"),
    ("a 100 N tap on the 12 g tip", ("peak_force = 0.4", "peak_force = 100.0"), "impact[0].peak_force",
     "pulse_1_peak"),
    ("a plate stiffer than the FMU declares", (PULSE, 'kind = "plate"\nnormal = [1.0, 0.0, 0.0]\n'
                                                      'path = [[0.5, -0.06], [1.0, 0.003]]\nstiffness = 1e9'),
     "impact[0].stiffness", "obstacle_1_stiffness"),
    ("a missing golden file", ("[dut]", '[golden]\ntrace = "fixtures/golden/no-such.parquet"\n'
                                        'signals = ["truth.theta_x"]\n\n[dut]'), "golden.trace", "no golden file"),
    ("traces of 110 GiB (a tiny step for an hour)", ("duration = 2.0", "duration = 3600.0\nstep = 2e-5\n"
                                                                       "dut_phase = 1e-5"),
     "plan.duration", "GiB"),
    ("a step under the nanosecond clock", ("duration = 2.0", "duration = 2.0\nstep = 1e-10\ndut_phase = 1e-11"),
     "plan.step", None),
    ("duration as a string", ("duration = 2.0", 'duration = "2.0"'), "plan.duration", "valid number"),
    ("duration as a bool", ("duration = 2.0", "duration = true"), "plan.duration", "valid number"),
    ("expect.value nan", ("value = 1.0", "value = nan"), "expect[0].value", "finite"),
    ("a NaN golden tolerance", ("[dut]", '[golden]\ntrace = "fixtures/golden/tendril-golden-swing.parquet"\n'
                                         'signals = ["truth.theta_x"]\ntolerance = { "truth.theta_x" = nan }\n\n[dut]'),
     'golden.tolerance."truth.theta_x"', "finite"),
    ("window inf", ("duration = 2.0", "duration = 2.0\nwindow = inf"), "plan.window", "finite"),
    ("any callable as the DUT", ('node = "harness.reference:ThresholdNode"', 'node = "builtins:print"'), "dut.node",
     "not a node class"),
    ("a class without step as the DUT", ('node = "harness.reference:ThresholdNode"',
                                         'node = "harness.plan.schema:Plan"'), "dut.node", "step"),
    ("a DUT node without a module (was: Empty module name)",
     ('node = "harness.reference:ThresholdNode"', 'node = ":X"'), "dut.node", "names no module"),
    ("bitrate 1e12 (a float)", ("duration = 2.0", "duration = 2.0\nbitrate = 1e12"), "plan.bitrate", None),
    ("bitrate 10^12", ("duration = 2.0", "duration = 2.0\nbitrate = 1000000000000"), "plan.bitrate", "1000000"),
    ("tables nested deeper than a plan needs", _config("deep = " + "[" * 20 + "]" * 20), "dut.config.deep",
     "nested too deep"),
]


def _run_bad(tmp_path, capsys, text: str) -> tuple[Path, str]:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "Traceback" not in error, error
    return path, error


@pytest.mark.parametrize("description,change,key,fragment", MEASURED,
                         ids=[c[0] if isinstance(c, tuple) else c.id for c in MEASURED])
def test_measured_broken_plans_are_refused_at_load(tmp_path, capsys, description, change, key, fragment):
    old, new = change
    assert old in BASE, description
    path, error = _run_bad(tmp_path, capsys, BASE.replace(old, new, 1))
    assert f"{path}: {key}" in error, error
    assert fragment is None or fragment in error, error


def test_a_fifo_as_the_plan_is_refused_without_blocking(tmp_path, capsys):
    fifo = tmp_path / "plan.toml"
    os.mkfifo(fifo)
    assert main(["run", str(fifo), "--no-progress"]) == 2
    error = capsys.readouterr().err.strip()
    assert str(fifo) in error and "not a regular file" in error and len(error.splitlines()) == 1


def test_a_device_as_the_plan_is_refused_without_reading_it(capsys):
    assert main(["run", "/dev/zero", "--no-progress"]) == 2
    error = capsys.readouterr().err.strip()
    assert "/dev/zero" in error and "not a regular file" in error


def test_a_huge_plan_file_is_refused(tmp_path, capsys):
    path, error = _run_bad(tmp_path, capsys, BASE + "#" * (1 << 20) + "\n")
    assert "more than a plan's" in error


def test_5000_nested_brackets_are_refused_cleanly(tmp_path, capsys):
    path, error = _run_bad(tmp_path, capsys, BASE + "\n[extra]\nx = " + "[" * 5000 + "]" * 5000 + "\n")
    assert str(path) in error and "nested too deep" in error


def test_at_least_one_row_per_measured_case():
    assert len(MEASURED) >= 45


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
