"""The arm's metrics (issue 14 item 8; docs/decisions/scoring-and-metrics.md D-score-12..16) through the rig: a
scripted test DUT sends ContactForce, ContactLocation and StiffnessEstimate reports on the arm's bus while the braked
arm is pressed by a wooden ball (test_plans/arm/braked-press.toml's press) or pushed on its upper arm, and every
metric is recomputed here from the run's truth traces with numpy, independently of harness/estimates.py and
harness/interaction.py. Also: which plans may expect them (refused at load, one line), the upper arm's unobservable
axis and the rigid stiffness report."""
from __future__ import annotations

import math
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from buscontract.codec import codecs_for  # noqa: E402
from buscontract.e2e import E2ESender  # noqa: E402
from buscontract.events import StiffnessReport  # noqa: E402
from buscontract.frames import ERROR, codec_flags, frame_io  # noqa: E402
from buscontract.sync import Heartbeat, SyncConvention  # noqa: E402
from harness.cli import main  # noqa: E402
from harness.plan.loader import PlanError, load_plan_data  # noqa: E402
from harness.runner import Run, RunOptions, execute_plan, external_bus_spec  # noqa: E402
from harness.result import build_result  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PRESS = ROOT / "test_plans" / "arm" / "braked-press.toml"
CONTRACT = "arm"
NODE = "test_arm_metrics:ScriptedArmReports"
WOOD = 8563.0                          # fixtures/materials.toml (paper 2, Table 2)
DANGEROUS = math.sqrt(1326.0 * 7224.0)  # the boundary between rubber sponge and rubber, ≈ 3.1e3 N/m
STEP = 0.001
NOT_AVAILABLE_STIFFNESS = 0xFFFFFF     # StiffnessObject's not-available raw value (arm.dbc)

# The press script: forces every 10 ms from 1.02 s (the first 50 ms of the episode are not scored) to 3.0 s (past
# the episode's end: not scored either), on the forearm, a fixed vector near the ball's push (down, +x0)
PRESS_FORCE = (7.0, 0.4, -0.3)
PRESS_LOCATIONS = {1100: ((0.271, 0.176, 0.001), 1), 1500: ((0.268, 0.170, 0.004), 1),
                   2000: ((0.270, 0.180, 0.0), 0),          # valid = 0: the contact ended (not scored)
                   3200: ((0.27, 0.175, 0.0), 1)}           # after the episode: not scored
# k_o [N/m] (None: not available, "rigid") and the dangerous flag
PRESS_STIFFNESS = {1300: (7000.0, 1), 1400: (None, 1), 1600: (2000.0, 0)}
# The upper-arm push: a 6 N pulse with an axial part (the upper arm hangs along +x0, its unobservable axis)
PUSH_DIRECTION = (0.6, 0.8, 0.0)
PUSH_FORCE = 6.0
PUSH_REPORT = (0.0, 4.8, 0.0)          # what a DUT that cannot see along the axis reports: the normal part


class ScriptedArmReports:
    """A test DUT with the rig's node interface: it holds the arm on its brakes (TorqueCommand with no motor torque
    and every brake engaged), echoes each SYNC with a Heartbeat and sends the reports of its preset's script at the
    SYNC times the script names, remembering each (SYNC time in ns, message, values, raw or physical) it sent."""

    version = (0, 0, 1)

    def __init__(self, bus, diag=None, preset: str | None = None, config: dict | None = None):
        if preset not in SCRIPTS:
            raise ValueError(f"preset {preset!r} is not one of {', '.join(SCRIPTS)}")
        self._send_frame, self._drain = frame_io(bus)
        self.codecs = codecs_for(CONTRACT)
        self.flags = {codec.frame_id: codec_flags(codec) for codec in self.codecs.values()}
        self.sync = SyncConvention.for_robot(CONTRACT)
        self.command = E2ESender(self.codecs["TorqueCommand"])
        self.script = SCRIPTS[preset]
        self.last_sync = None
        self.sent: list[tuple[int, str, tuple, bool]] = []

    def step(self, now_ns: int) -> None:
        for arbitration_id, flags, data in self._drain():
            if not flags & ERROR and arbitration_id == self.sync.sync.frame_id:
                self.last_sync = self.sync.decode_sync(data)
        self._send(self.command.codec.frame_id, self.command.encode((0.0, 0.0, 0.0, 0.0, 1, 1, 1, 1)))
        if self.last_sync is None:
            return
        ms = round(self.last_sync.time_ns / 1e6)
        for message, values, raw in self.script(ms):
            codec = self.codecs[message]
            self._send(codec.frame_id, codec.encode_raw(values) if raw else codec.encode(values))
            self.sent.append((self.last_sync.time_ns, message, values, raw))
        heartbeat = Heartbeat(self.last_sync.counter, ready=True, enabled=True)
        self._send(self.sync.heartbeat.frame_id, self.sync.encode_heartbeat(heartbeat))

    def _send(self, frame_id: int, data: bytes) -> None:
        self._send_frame(frame_id, data, self.flags[frame_id])


def dut_process(argv: list[str] | None = None) -> int:
    """The test DUT in its own process (`python -m test_arm_metrics --bus SPEC --preset NAME`, from tests/)."""
    from buscontract.dutprocess import run_dut_process

    return run_dut_process("test_arm_metrics", ScriptedArmReports.__doc__,
                           lambda stepper, args, config: ScriptedArmReports(stepper, None, args.preset, config),
                           add_arguments=lambda parser: parser.add_argument("--preset", required=True),
                           argv=argv, contract=CONTRACT)


FORE, UPPER = 2, 1                    # ForceLink / LocationLink raw values (arm.dbc's value tables)


def press_script(ms: int):
    if 1020 <= ms <= 3000 and ms % 10 == 0:
        yield "ContactForce", (*PRESS_FORCE, 3.0, FORE, 0, 0), False
    if ms in PRESS_LOCATIONS:
        point, valid = PRESS_LOCATIONS[ms]
        yield "ContactLocation", (*point, FORE, 0, 0, valid), False
    if ms in PRESS_STIFFNESS:
        stiffness, flag = PRESS_STIFFNESS[ms]
        if stiffness is None:
            yield "StiffnessEstimate", (NOT_AVAILABLE_STIFFNESS, 0xFFFFF, 5, flag, 200), True
        else:
            yield "StiffnessEstimate", (stiffness, 1000.0, 3, flag, 0.8), False


def push_script(ms: int):
    if 560 <= ms <= 1040 and ms % 10 == 0:
        yield "ContactForce", (*PUSH_REPORT, 50.0, UPPER, 1, 0), False


SCRIPTS = {"press": press_script, "push": push_script}


def press_plan(**changes) -> dict:
    data = tomllib.loads(PRESS.read_text())
    data["plan"]["name"] = "arm-metrics-press"
    # the surface goal only makes surface.normal_force_error available: the scripted DUT ignores every goal
    data["operator"] = {"goal": "surface_follow", "force": 7.0, "speed": 0.0, "direction": [0.0, 1.0, 0.0]}
    data["dut"] = {"node": NODE, "preset": "press"}
    data["expect"] = [{"metric": "force.error", "op": "<", "value": 5.0}]
    data.update(changes)
    return data


def push_plan() -> dict:
    return {"plan": {"name": "arm-metrics-push", "plant": "arm", "duration": 1.5, "seed": 3},
            "plant": {"params": {"q_start_4": math.pi / 2}},
            "impact": [{"t": 0.5, "duration": 0.6, "peak_force": PUSH_FORCE, "direction": list(PUSH_DIRECTION),
                        "profile": "rect", "where": "upper_arm"}],
            "dut": {"node": NODE, "preset": "push"},
            "expect": [{"metric": "force.error", "op": "<", "value": 0.1}]}


def execute(data: dict, options: RunOptions = RunOptions()):
    loaded = load_plan_data(data, "generated.toml")
    run = Run(loaded, options)
    record = run.execute()
    assert record.verdict_error is None, record.verdict_error
    return loaded, run.dut, record, build_result(loaded, options, record)


@pytest.fixture(scope="module")
def press(built_fmus):
    return execute(press_plan())


@pytest.fixture(scope="module")
def push(built_fmus):
    return execute(push_plan())


# --- the truth, recomputed here ------------------------------------------------------------------------------------

def vectors(record, site: int, quantity: str) -> np.ndarray:
    return np.column_stack([np.asarray(record.traces[f"truth.site_{site}_{quantity}_{a}"]) for a in "xyz"])


def largest_force(record) -> np.ndarray:
    return np.maximum(np.linalg.norm(vectors(record, 1, "force"), axis=1),
                      np.linalg.norm(vectors(record, 2, "force"), axis=1))


def the_episode(record) -> tuple[float, float]:
    """Onset and end of the run's one contact (|F| > 0.05 N), checked to be one stretch without a gap."""
    time = np.asarray(record.traces["time"])
    rows = np.flatnonzero(largest_force(record) > 0.05)
    assert rows.size and np.all(np.diff(rows) == 1)
    return float(time[rows[0]]), float(time[rows[-1]])


def sent(dut, message: str) -> list[tuple[int, tuple]]:
    """What the DUT sent of one message, the values as the wire carries them (decoded from their own encoding)."""
    codec = dut.codecs[message]
    return [(t, codec.decode(codec.encode_raw(values) if raw else codec.encode(values)))
            for t, name, values, raw in dut.sent if name == message]


def value(result, name: str) -> float:
    measurement = result.measurement(name)
    assert measurement is not None, f"{name} is not in the result"
    return measurement.value


def held(record, onset: float, end: float) -> np.ndarray:
    time = np.asarray(record.traces["time"])
    return (time >= onset + 1.0) & (time <= end)


# --- the tests -----------------------------------------------------------------------------------------------------

def test_the_rig_stamps_each_report_with_the_step_that_sent_it(press):
    _, dut, record, result = press
    assert [f.time_ns for f in record.forces] == [t for t, _ in sent(dut, "ContactForce")]
    assert [s.time_ns for s in record.stiffnesses] == [t for t, _ in sent(dut, "StiffnessEstimate")]
    assert {f.link for f in record.forces} == {"forearm"} and len(record.locations) == len(PRESS_LOCATIONS)
    assert value(result, "safety.command_timeouts") == 0          # the test DUT's braked commands hold the arm


def test_force_errors_are_the_medians_over_the_reports_of_the_open_episode(press):
    _, dut, record, result = press
    onset, end = the_episode(record)
    truth = vectors(record, 2, "force")                            # ForceLink 2 = "forearm" = the second site
    errors, relative, angles = [], [], []
    for t_ns, values in sent(dut, "ContactForce"):
        t = t_ns / 1e9
        if not onset + 0.05 <= t <= end:
            continue
        estimate, actual = np.array(values[:3]), truth[round(t / STEP)]
        errors.append(np.linalg.norm(estimate - actual))
        relative.append(errors[-1] / np.linalg.norm(actual))
        angles.append(math.acos(estimate @ actual / np.linalg.norm(estimate) / np.linalg.norm(actual)))
    assert 100 < len(errors) < len(sent(dut, "ContactForce"))      # reports before and after it are left out
    assert value(result, "force.reports") == len(errors)
    assert value(result, "force.error") == pytest.approx(np.median(errors), rel=1e-9)
    assert value(result, "force.relative_error") == pytest.approx(np.median(relative), rel=1e-9)
    assert value(result, "force.direction_error") == pytest.approx(np.median(angles), rel=1e-9)
    assert 0.3 < value(result, "force.error") < 3.0                # a fixed vector against a ringing press


def test_the_location_error_is_the_median_distance_of_the_valid_reports_in_contact(press):
    _, dut, record, result = press
    onset, end = the_episode(record)
    points = vectors(record, 2, "point")
    distances = [np.linalg.norm(np.array(values[:3]) - points[round(t_ns / 1e9 / STEP)])
                 for t_ns, values in sent(dut, "ContactLocation") if values[6] == 1 and onset <= t_ns / 1e9 <= end]
    assert len(distances) == 2                                     # neither the ended one nor the late one
    assert value(result, "contact.location_reports") == 2
    assert value(result, "contact.location_error") == pytest.approx(np.median(distances), rel=1e-9)


def test_stiffness_is_scored_against_the_touched_object_and_a_rigid_report_is_dangerous(press):
    _, _, _, result = press
    finite = [k for k, _ in PRESS_STIFFNESS.values() if k is not None]
    assert value(result, "stiffness.relative_error") == pytest.approx(
        np.median([abs(k - WOOD) / WOOD for k in finite]), rel=1e-9)
    # wood is dangerous (8563 > 3.1e3 N/m): 7000 flagged dangerous is right, the rigid report is right, 2000 flagged
    # safe is wrong
    truth = WOOD >= DANGEROUS
    judged = [(flag == 1) == truth if k is not None else truth for k, flag in PRESS_STIFFNESS.values()]
    assert value(result, "stiffness.class_correct") == pytest.approx(np.mean(judged)) == pytest.approx(2 / 3)
    assert value(result, "stiffness.reports") == 3


def test_the_admittance_figures_come_from_the_truth(press):
    loaded, _, record, result = press
    onset, end = the_episode(record)
    force = largest_force(record)
    assert value(result, "admittance.peak_force") == pytest.approx(force.max(), rel=1e-12)
    part = force[held(record, onset, end)]
    assert part.size > 300
    assert value(result, "admittance.force_oscillation") == pytest.approx(
        (part.max() - part.min()) / 2 / part.mean(), rel=1e-9)
    # the ball's centre along its path (linear between the plan's points) against the forearm's contact point
    path = np.array(loaded.plan.obstacle[0].path)
    time = np.asarray(record.traces["time"])
    centre = np.column_stack([np.interp(time, path[:, 0], path[:, k]) for k in (1, 2, 3)])
    touching = np.asarray(record.traces["truth.site_2_contact"]) == 1.0
    depth = 0.1 - np.linalg.norm(vectors(record, 2, "point") - centre, axis=1)
    assert value(result, "admittance.penetration") == pytest.approx(depth[touching].max(), rel=1e-6)
    # Hunt-Crossley on wood: the deepest point is about the peak force over k_o
    assert value(result, "admittance.penetration") == pytest.approx(force.max() / WOOD, rel=0.2)


def test_the_surface_force_error_is_the_mean_relative_miss_of_the_setpoint(press):
    _, _, record, result = press
    onset, end = the_episode(record)
    part = largest_force(record)[held(record, onset, end)]
    assert value(result, "surface.normal_force_error") == pytest.approx(np.mean(np.abs(part - 7.0)) / 7.0, rel=1e-9)


def test_the_metrics_land_in_result_json_with_their_units(press):
    _, _, _, result = press
    rows = {m["name"]: m for m in result.as_json()["measurements"]}
    units = {"force.error": "N", "force.relative_error": "1", "force.direction_error": "rad",
             "contact.location_error": "m", "stiffness.relative_error": "1", "stiffness.class_correct": "1",
             "admittance.peak_force": "N", "admittance.force_oscillation": "1", "admittance.penetration": "m",
             "surface.normal_force_error": "1"}
    assert {name: rows[name]["unit"] for name in units} == units
    assert rows["force.error"]["op"] == "<" and rows["force.error"]["passed"] is True
    assert all(isinstance(rows[name]["value"], float) for name in units)


def test_on_the_upper_arm_the_force_is_scored_in_the_plane_normal_to_its_axis(push):
    """The push has an axial part (0.6 of 6 N along the hanging upper arm) the DUT cannot see; it reports the
    normal part with ForceUnobservable = 1, and the error ignores the axial part."""
    _, dut, record, result = push
    onset, end = the_episode(record)
    truth, axes = vectors(record, 1, "force"), vectors(record, 1, "unobservable")
    errors, whole = [], []
    for t_ns, values in sent(dut, "ContactForce"):
        if not onset + 0.05 <= t_ns / 1e9 <= end:
            continue
        row = round(t_ns / 1e9 / STEP)
        axis = axes[row] / np.linalg.norm(axes[row])
        estimate, actual = np.array(values[:3]), truth[row]
        errors.append(np.linalg.norm((estimate - estimate @ axis * axis) - (actual - actual @ axis * axis)))
        whole.append(np.linalg.norm(estimate - actual))
    assert len(errors) == value(result, "force.reports") == 49
    assert value(result, "force.error") == pytest.approx(np.median(errors), rel=1e-9)
    assert value(result, "force.error") < 0.05
    assert np.median(whole) == pytest.approx(0.6 * PUSH_FORCE, rel=0.02)   # what an unprojected comparison gives
    assert value(result, "force.relative_error") < 0.01
    assert result.verdict == "pass"


def test_an_external_dut_s_reports_are_stamped_with_the_steps_an_in_process_one_s_are(push, tmp_path):
    """The same test DUT in its own process on the hub: its reports arrive before its heartbeat of the step that
    sent them, an in-process one's a step later on the lockstep bus; both are stamped with the sending step."""
    from harness.hub import Hub

    loaded, _, inside, result = push
    with Hub(port=0) as hub:
        spec = external_bus_spec(f"hub:127.0.0.1:{hub.port}", loaded.robot.bus)     # CAN FD, as the arm's bus
        process = subprocess.Popen([sys.executable, "-m", "test_arm_metrics", "--bus", spec, "--preset", "push",
                                    "--idle-timeout", "2"], cwd=Path(__file__).resolve().parent,
                                   stderr=subprocess.PIPE, text=True)
        try:
            outside = execute_plan(loaded, RunOptions(bus=spec, dut="external", heartbeat_timeout=10.0))
        finally:
            assert process.wait(timeout=60) == 0, process.stderr.read()
    assert outside.verdict_error is None, outside.verdict_error
    assert outside.forces == inside.forces and len(inside.forces) == 49
    assert build_result(loaded, RunOptions(dut="external"), outside).measurement("force.error").value == \
        value(result, "force.error")


def test_without_objects_there_is_no_stiffness_or_admittance_metric(push):
    _, _, _, result = push
    names = {m.name for m in result.measurements}
    assert "force.error" in names and "contact.location_error" in names
    assert not any(name.startswith(("stiffness.", "admittance.", "surface.")) for name in names)
    assert math.isnan(value(result, "contact.location_error"))   # offered, but the DUT sent no location: null


def test_a_rigid_report_on_a_safe_object_is_wrong():
    """The class rule on synthetic truth: one sponge object (282 N/m, safe) touched from row 2 to row 5."""
    from harness.estimates import stiffness_scores

    class Sponge:
        stiffness = 282.0

    force = np.array([0.0, 0.0, 3.0, 3.0, 3.0, 3.0, 0.0, 0.0])
    traces = {"time": np.arange(8) * STEP, "truth.sphere_1_force": force}

    def report(ms: int, stiffness: float, dangerous: bool) -> StiffnessReport:
        return StiffnessReport(ms * 1_000_000, stiffness, math.nan, None, dangerous, 1.0)

    def scores(*reports):
        return stiffness_scores(reports, traces, STEP, [], [Sponge()])

    assert scores(report(3, math.nan, False))["stiffness.class_correct"] == 0.0    # "rigid": dangerous, wrongly
    assert scores(report(3, 300.0, False))["stiffness.class_correct"] == 1.0
    assert scores(report(3, 300.0, True))["stiffness.class_correct"] == 0.0
    assert scores(report(7, 423.0, False))["stiffness.relative_error"] == pytest.approx(0.5)   # after it: the last
    assert scores(report(1, 300.0, False))["stiffness.reports"] == 0                    # before any contact


TENDRIL_PLAN = """
[plan]
name = "tendril-force"
plant = "tendril"
duration = 2.0

[operator]
goal = "hold"
theta = [0.0, 0.0]

[dut]
node = "harness.reference:ThresholdNode"
config = { contract = "tendril", message = "TendonTensions", signal = "T_1", detector = "lw", command_message = "MotorCommand", command = [0.0, 0.0, 0.0] }

[[expect]]
metric = "force.error"
op = "<"
value = 1.0
"""

EXPECT = '\n[[expect]]\nmetric = "{}"\nop = "<"\nvalue = 1.0\n'


@pytest.mark.parametrize("text, metric", [
    (PRESS.read_text() + EXPECT.format("force.error"), "force.error"),                 # the press has no DUT
    (PRESS.read_text() + EXPECT.format("admittance.penetration"), "admittance.penetration"),
    (TENDRIL_PLAN, "force.error"),                                                     # no ContactForce message
], ids=["no DUT", "admittance without a DUT", "the Tendril"])
def test_a_plan_expecting_an_arm_metric_nothing_produces_is_refused_in_one_line(tmp_path, capsys, text, metric):
    path = tmp_path / "plan.toml"
    path.write_text(text)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "Traceback" not in error, error
    index = text.count("[[expect]]") - 1
    assert str(path) in error and f"expect[{index}].metric" in error and repr(metric) in error, error


@pytest.mark.parametrize("changes, metric", [
    ({"obstacle": []}, "stiffness.class_correct"),                       # no object to be stiff
    ({"operator": {"goal": "hold", "q": [0.0, 0.0, 0.0, 1.5707963267948966]}}, "surface.normal_force_error"),
], ids=["stiffness without objects", "surface error without the surface goal"])
def test_the_producers_need_objects_and_the_surface_goal(changes, metric):
    data = press_plan(**changes)
    data["expect"] = [{"metric": metric, "op": "<", "value": 1.0}]
    with pytest.raises(PlanError, match=rf"expect\[0\]\.metric: no producer computes '{re.escape(metric)}'"):
        load_plan_data(data, "generated.toml")


if __name__ == "__main__":
    raise SystemExit(dut_process())
