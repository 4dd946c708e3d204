"""The arm's DUT node (contact.arm:ArmNode) through the rig: the arm moves joint 4 at constant speed into a small
ball of one of paper 2's materials at P_C (a pose that loads joint 4 alone, as in test_arm_physics.py), detects the
contact by the torque test, estimates the object's stiffness during the transition, yields with the admittance set
of its class, and reports events, force, location and stiffness on the bus. What is judged here comes from the CAN
log and the plant's truth, as a user of the rig would read them."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import can
import cantools
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import arm_oracle as oracle  # noqa: E402
from contact.stiffness import TABLE_2_MATERIALS  # noqa: E402
from harness.plan.loader import load_plan_data  # noqa: E402
from harness.runner import RunOptions, run_plan  # noqa: E402

DBC = cantools.database.load_file(str(Path(__file__).resolve().parents[1] / "buscontract" / "dbc" / "arm.dbc"))
EPOCH = 946684800.0                   # the CAN log's time zero, 2000-01-01
P_C, BALL = 0.175, 0.01
MAX_ACCELERATION = 0.25               # rad/s², the preset's move ramps (contact/presets/arm.toml)
FORE = 3


def joint_4_only_pose() -> tuple[np.ndarray, np.ndarray]:
    """The pose of test_arm_physics.py's stiffness test: a force along x4 at 4p = (0, -P_C, 0) loads joint 4 alone."""
    from scipy.optimize import brentq

    def fold(q4):
        q = (0.0, 0.0, 0.0, q4)
        upper = oracle.point(q, 1, [0, 1, 0]) - oracle.point(q, 1, [0, 0, 0])
        forearm = oracle.point(q, FORE, [0, -1, 0]) - oracle.point(q, FORE, [0, 0, 0])
        return upper @ forearm + P_C / 0.30

    q4 = brentq(fold, 0.0, math.pi)
    q = np.array([0.5 * math.pi - q4, 0.0, 0.0, q4])
    return q, oracle.point(q, FORE, [1, 0, 0]) - oracle.point(q, FORE, [0, 0, 0])


def material_plan(material: str, speed: float = 0.1) -> dict:
    """Joint 4 starts 0.05 rad short of touching and moves on at `speed` from t = 1 s (paper 2 §4.2)."""
    q, x4 = joint_4_only_pose()
    centre = oracle.point(q, FORE, [0.03, -P_C, 0.0]) + BALL * x4          # touching at q
    start, end = q.copy(), q.copy()
    start[3] -= 0.05
    end[3] += 0.3
    return {"plan": {"name": f"arm-{material}", "plant": "arm", "duration": 3.5, "seed": 3},
            "plant": {"params": {f"q_start_{i + 1}": float(start[i]) for i in range(4)}},
            "operator": {"goal": "move_to", "q": [float(v) for v in end], "at": 1.0,
                         # the trapezoid's cruise is `speed`: a t_b (T - t_b) = D with t_b = speed / a
                         "duration": 0.35 / speed + speed / MAX_ACCELERATION},
            "obstacle": [{"kind": "sphere", "material": material, "center": [float(c) for c in centre],
                          "radius": BALL}],
            "dut": {"node": "contact.arm:ArmNode", "preset": "paper2"}}


def run(material: str, folder: Path):
    result = run_plan(load_plan_data(material_plan(material), "generated.toml"), RunOptions(out_dir=str(folder)))
    run_dir = folder / f"arm-{material}"
    import pyarrow.parquet as pq
    traces = pq.read_table(run_dir / "traces.parquet").to_pydict()
    return result, _reports(run_dir), {k: np.asarray(v, dtype=float) for k, v in traces.items()}


def _reports(run_dir: Path) -> dict[str, list[tuple[float, dict]]]:
    """The DUT's reports on the main bus, decoded from the run's CAN log: message -> [(time [s], signals)]."""
    reports: dict[str, list[tuple[float, dict]]] = {}
    for frame in can.BLFReader(str(run_dir / "can.blf")):
        if frame.channel != 1 or frame.arbitration_id < 0x400:
            continue
        message = DBC.get_message_by_frame_id(frame.arbitration_id)
        reports.setdefault(message.name, []).append((frame.timestamp - EPOCH,
                                                     message.decode(frame.data, decode_choices=True)))
    return reports


@pytest.fixture(scope="module")
def wood(tmp_path_factory, built_fmus):
    return run("wood", tmp_path_factory.mktemp("wood"))


def test_the_node_detects_the_wood_estimates_it_dangerous_and_yields(wood):
    result, reports, traces = wood
    time, force = traces["time"], traces["truth.sphere_1_force"]
    onset = time[np.flatnonzero(force > 0.05)[0]]
    (event,) = [value for _, value in reports["ContactEventValue"]]
    (event_time,) = [value["EventTime"] for _, value in reports["ContactEvent"]]
    assert event["Detector"] == "torque" and 0.0 <= event_time - onset < 0.03
    (stiffness,) = [value for _, value in reports["StiffnessEstimate"]]
    assert stiffness["StiffnessDangerous"] == "dangerous" and stiffness["StiffnessClass"] in ("rubber", "wood")
    states = [value["ControllerState"] for _, value in reports["ControllerMode"]]
    order = [s for k, s in enumerate(states) if k == 0 or s != states[k - 1]]
    assert order == ["hold", "move_to", "estimation", "admittance"]
    assert force.max() < 5.0 and force[-1] < 0.2 * force.max()             # it stopped and gave way


def test_the_force_and_location_reports_match_the_truth(wood):
    _, reports, traces = wood
    time = traces["time"]
    located = 0
    for t, value in reports["ContactLocation"]:
        row = int(round(t * 1000)) - 1                                      # the step the report was sent in
        # a light touch lights one or two taxels (each 22 mm apart), and the skin frame may be 10 ms old: judge
        # the firm part of the press
        if traces["truth.sphere_1_force"][row] > 1.2:
            truth = np.array([traces[f"truth.site_2_point_{a}"][row] for a in "xyz"])
            reported = np.array([value[f"Location{a}"] for a in "XYZ"])
            assert value["LocationLink"] == "forearm" and np.linalg.norm(reported - truth) < 0.003
            located += 1
    assert located >= 2
    valid = [value["LocationValid"] for _, value in reports["ContactLocation"]]
    assert valid[-1] == "ended"                                              # the contact's end is reported
    # the force estimate is quasi-static: while the forearm bounces off the wood it lags (the press test judges it)
    assert {str(value["ForceLink"]) for _, value in reports["ContactForce"]} == {"forearm"} and time[-1] > 3.0


def test_a_force_pressed_on_the_held_forearm_is_reported_within_10_percent_and_10_degrees(tmp_path, built_fmus):
    """Paper 2 §3: a known force on the forearm (a scripted 4 N push for 1 s at the plant's pulse point, P_C = 0.175 m
    from the elbow on the skin's middle line) against the arm holding its pose; once the node has yielded and
    settled, its ContactForce is the push (measured: 4-6 % and 2-3 degrees)."""
    direction = np.array([0.3, -0.2, -0.93])
    direction /= np.linalg.norm(direction)
    plan = {"plan": {"name": "arm-press", "plant": "arm", "duration": 3.5, "seed": 5},
            "plant": {"params": {"q_start_1": 0.3, "q_start_2": 0.2, "q_start_3": -0.3, "q_start_4": 1.0}},
            "operator": {"goal": "hold", "q": [0.3, 0.2, -0.3, 1.0]},
            "impact": [{"t": 1.0, "duration": 1.0, "peak_force": 4.0, "direction": [float(c) for c in direction],
                        "profile": "rect", "where": "forearm"}],
            "dut": {"node": "contact.arm:ArmNode", "preset": "paper2"}}
    run_plan(load_plan_data(plan, "generated.toml"), RunOptions(out_dir=str(tmp_path)))
    reports = _reports(tmp_path / "arm-press")
    settled = [value for t, value in reports["ContactForce"] if 1.5 <= t <= 1.95]
    assert len(settled) > 30
    errors, angles = [], []
    for value in settled:
        reported = np.array([value[f"Force{a}"] for a in "XYZ"])
        errors.append(np.linalg.norm(reported - 4.0 * direction) / 4.0)
        angles.append(math.acos(np.clip(reported @ direction / np.linalg.norm(reported), -1.0, 1.0)))
    assert np.median(errors) < 0.10 and np.median(angles) < math.radians(10.0)


@pytest.mark.parametrize("material, dangerous", [("sponge", "safe"), ("rubber_sponge", "safe"),
                                                 ("rubber", "dangerous"), ("aluminium", "dangerous")])
def test_each_material_is_classed_safe_or_dangerous(material, dangerous, tmp_path, built_fmus):
    _, reports, traces = run(material, tmp_path)
    (stiffness,) = [value for _, value in reports["StiffnessEstimate"]]
    assert stiffness["StiffnessDangerous"] == dangerous
    if material == "aluminium":
        assert stiffness["StiffnessClass"] == "rigid"


def _free_plan(name: str, **extra) -> dict:
    """The arm moving freely through three joints from t = 0 (the goal sent before the node's first sample)."""
    plan = {"plan": {"name": name, "plant": "arm", "duration": 6.0, "seed": 9},
            "plant": {"params": {"q_start_1": 0.2, "q_start_2": 0.2, "q_start_3": -0.3, "q_start_4": 0.8}},
            "operator": {"goal": "move_to", "q": [0.6, 0.9, -0.1, 1.3], "duration": 4.0, "at": 0.0},
            "dut": {"node": "contact.arm:ArmNode", "preset": "paper2"}}
    plan.update(extra)
    return plan


def test_free_motion_is_no_contact_and_the_goal_is_reached(tmp_path, built_fmus):
    """No object: the bias tracker follows the sensors' pose-dependent error through a 0.7 rad move, no contact is
    reported, the controller never leaves free motion and says the goal is reached, and the links get there."""
    run_plan(load_plan_data(_free_plan("arm-free"), "generated.toml"), RunOptions(out_dir=str(tmp_path)))
    reports = _reports(tmp_path / "arm-free")
    assert "ContactEvent" not in reports and "StiffnessEstimate" not in reports
    states = {str(value["ControllerState"]) for _, value in reports["ControllerMode"]}
    assert states == {"move_to"}
    assert reports["ControllerMode"][-1][1]["ControllerGoalReached"] == 1
    import pyarrow.parquet as pq
    traces = pq.read_table(tmp_path / "arm-free" / "traces.parquet").to_pydict()
    reached = [traces[f"truth.q_{i}"][-1] for i in range(1, 5)]
    assert np.abs(np.array(reached) - [0.6, 0.9, -0.1, 1.3]).max() < 0.01


def test_a_dropped_torque_reading_is_a_lost_sample_not_a_contact(tmp_path, built_fmus):
    """The plant side sends a signal's not-available value on a dropout (−13.1 N·m on a torque): the node must
    treat the sample as lost, not as a 14 N·m external torque."""
    faults = [{"signal": "tau_J_4", "kind": "dropout", "start": 2.0, "end": 2.005},
              {"signal": "theta_2", "kind": "dropout", "start": 3.0, "end": 3.003}]
    plan = _free_plan("arm-dropout", fault=faults)
    run_plan(load_plan_data(plan, "generated.toml"), RunOptions(out_dir=str(tmp_path)))
    reports = _reports(tmp_path / "arm-dropout")
    assert "ContactEvent" not in reports
    assert {str(value["ControllerState"]) for _, value in reports["ControllerMode"]} == {"move_to"}


def test_a_push_that_starts_inside_the_start_up_guard_is_acted_on_when_it_ends(tmp_path, built_fmus):
    plan = {"plan": {"name": "arm-early", "plant": "arm", "duration": 2.5, "seed": 5},
            "plant": {"params": {"q_start_1": 0.3, "q_start_2": 0.2, "q_start_3": -0.3, "q_start_4": 1.0}},
            "operator": {"goal": "hold", "q": [0.3, 0.2, -0.3, 1.0]},
            "impact": [{"t": 0.9, "duration": 1.0, "peak_force": 4.0, "direction": [0.30076794, -0.20051196, -0.93238061],
                        "profile": "rect", "where": "forearm"}],
            "dut": {"node": "contact.arm:ArmNode", "preset": "paper2"}}
    run_plan(load_plan_data(plan, "generated.toml"), RunOptions(out_dir=str(tmp_path)))
    reports = _reports(tmp_path / "arm-early")
    states = [str(value["ControllerState"]) for _, value in reports["ControllerMode"]]
    assert "admittance" in states and len(reports["ContactForce"]) > 50
    assert all(t >= 1.0 for t, _ in reports["ContactForce"])               # nothing before the guard ends


@pytest.mark.parametrize("lever, speed", [(0.21, 0.07), (0.14, 0.12)], ids=["far-slow", "near-fast"])
@pytest.mark.parametrize("material, dangerous", [("sponge", "safe"), ("rubber_sponge", "safe"),
                                                 ("rubber", "dangerous")])
def test_the_classes_hold_at_other_levers_and_speeds(material, dangerous, lever, speed, tmp_path, built_fmus):
    """Nothing tuned to the plans' P_C = 0.175 m at 0.1 rad/s: the ball elsewhere on the skin, the joint faster or
    slower, and each material still comes out on its side of paper 2's safe/dangerous line, its stiffness within
    the issue's 25 % (the skin's lever enters squared)."""
    q, x4 = joint_4_only_pose()
    plan = material_plan(material, speed)
    centre = oracle.point(q, FORE, [0.03, -lever, 0.0]) + BALL * x4
    plan["obstacle"][0]["center"] = [float(c) for c in centre]
    run_plan(load_plan_data(plan, "generated.toml"), RunOptions(out_dir=str(tmp_path)))
    reports = _reports(tmp_path / f"arm-{material}")
    (stiffness,) = [value for _, value in reports["StiffnessEstimate"]]
    assert stiffness["StiffnessDangerous"] == dangerous
    truth = dict(TABLE_2_MATERIALS)[material]
    assert abs(stiffness["StiffnessObject"] / truth - 1.0) < 0.25


def test_surface_following_holds_the_force_on_a_tilted_table_at_another_pose_force_and_speed(tmp_path, built_fmus):
    """Paper 2 Fig. 9 on a schedule the plan does not contain: a rubber table tilted 8°, another pose, 3.5 N at
    3 cm/s in a direction with a part along the normal (dropped); the node must learn the tilt from the force."""
    tilt = math.radians(8.0)
    normal = [-math.cos(tilt), 0.0, math.sin(tilt)]
    plan = {"plan": {"name": "arm-surface-other", "plant": "arm", "duration": 5.0, "seed": 13},
            "plant": {"params": {"q_start_1": -0.2, "q_start_2": -0.2, "q_start_3": 0.1, "q_start_4": 1.3,
                                 "friction_mu": 0.3}},
            "operator": {"goal": "surface_follow", "force": 3.5, "speed": 0.03, "direction": [0.3, 1.0, 0.0],
                         "at": 1.0},
            "obstacle": [{"kind": "plane", "material": "rubber", "normal": normal, "offset": 0.0}],
            "dut": {"node": "contact.arm:ArmNode", "preset": "paper2"}}
    q = (-0.2, -0.2, 0.1, 1.3)
    end = oracle.point(q, FORE, [0.0, -0.30, 0.0])
    plan["obstacle"][0]["offset"] = float(np.dot(normal, end) - 0.03 - 0.004)      # 4 mm below the rounded end
    result = run_plan(load_plan_data(plan, "generated.toml"), RunOptions(out_dir=str(tmp_path)))
    values = {m.name: m.value for m in result.measurements}
    assert values["surface.normal_force_error"] < 0.2
    reports = _reports(tmp_path / "arm-surface-other")
    assert {str(value["ControllerState"]) for t, value in reports["ControllerMode"] if t > 1.01} == {"surface_follow"}
    import pyarrow.parquet as pq
    traces = pq.read_table(tmp_path / "arm-surface-other" / "traces.parquet").to_pydict()
    points = np.array([traces[f"truth.site_2_point_{c}"] for c in "xyz"]).T[-1500:]
    slid = points[-1] - points[0]
    assert np.linalg.norm(slid) > 0.03 * 1.5 * 0.9                    # it slid at about its speed
    assert abs(np.dot(slid, normal)) < 0.002 * np.linalg.norm(slid)   # along the tilted table, not into it


def test_a_surface_never_found_ends_in_a_fault_with_the_arm_held(tmp_path, built_fmus):
    """No table under the arm: the approach goes the preset's search distance down, then the node reports
    `fault` and holds the links there instead of driving on into the elbow's singular pose."""
    plan = {"plan": {"name": "arm-no-surface", "plant": "arm", "duration": 8.0, "seed": 13},
            "plant": {"params": {"q_start_1": -0.3, "q_start_4": 1.5}},
            "operator": {"goal": "surface_follow", "force": 2.0, "speed": 0.02, "direction": [0.0, 1.0, 0.0],
                         "at": 1.0},
            "dut": {"node": "contact.arm:ArmNode", "preset": "paper2"}}
    run_plan(load_plan_data(plan, "generated.toml"), RunOptions(out_dir=str(tmp_path)))
    reports = _reports(tmp_path / "arm-no-surface")
    states = [(t, str(value["ControllerState"])) for t, value in reports["ControllerMode"]]
    faulted = [t for t, state in states if state == "fault"]
    assert faulted and all(state == "fault" for t, state in states if t >= faulted[0])
    assert "ContactEvent" not in reports
    import pyarrow.parquet as pq
    traces = pq.read_table(tmp_path / "arm-no-surface" / "traces.parquet").to_pydict()
    end = np.array([oracle.point([traces[f"truth.q_{i}"][k] for i in range(1, 5)], FORE, [0.0, -0.30, 0.0])
                    for k in (999, round(faulted[0] * 1000) + 200, len(traces["time"]) - 1)])
    went_down = end[1, 0] - end[0, 0]                  # x0 points down
    assert 0.045 < went_down < 0.056                   # the search distance, 5 cm
    assert np.linalg.norm(end[2] - end[1]) < 0.002     # and held there


def test_a_sponge_is_pushed_further_than_aluminium(tmp_path, built_fmus):
    """Paper 2 Fig. 7: the same approach at 0.1 rad/s goes millimetres into the sponge and hardly into aluminium."""
    depth = {}
    for material in ("sponge", "aluminium"):
        result, _, _ = run(material, tmp_path / material)
        depth[material] = {m.name: m.value for m in result.measurements}["admittance.penetration"]
    assert depth["sponge"] > 1e-3 and depth["sponge"] > 20.0 * depth["aluminium"]
