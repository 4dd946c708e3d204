"""The torque-sensing arm's bus contract (buscontract/dbc/arm.dbc and arm_diag.dbc) against MODELS.md §4c, paper 2
and DESIGN.md: priority classes, ranges and resolutions, E2E protection, CAN FD framing, the skin's two frames, the
goals, the DUT's reports, and the load table that puts the skin on the main bus; and the robot description, mapping
and sensors around it. The rules every contract keeps (bit fields, not-available values, units, send types) are in
test_buscontract_dbc.py."""
from __future__ import annotations

import math

import pytest

from buscontract.contract import PRIORITY_CLASSES, dbc_attribute, diag_signals, load_database, priority_class
from buscontract.e2e import e2e_layout
from buscontract.frame_bits import bus_load, message_loads, worst_case_classic_bits, worst_case_duration
from buscontract.goals import GoalError, goal_messages
from harness.bus.mapping import load_mapping
from harness.plan.fields import materials
from harness.robot import find_robot
from harness.sensors.chain import load_sensor_spec

MAIN = load_database("arm")
DIAG = load_database("arm", diag=True)
ARBITRATION, DATA = 1_000_000, 5_000_000
JOINTS = (1, 2, 3, 4)

# Paper 2 / MODELS.md §4c: torque sensor ranges FS and resolutions (LSB); encoders of 2^17 counts a revolution;
# the skin's 8 bits at G = 25.5 counts/N saturating at 10 N; pulses up to 100 N (the FMU's MODEL_MAX_PULSE_PEAK);
# the arm reaches 0.30 + 0.30 m plus the links' radius 0.03 m.
FULL_SCALE = {1: 12.5, 2: 10.5, 3: 4.5, 4: 4.5}
TORQUE_LSB = {1: 10.77e-3, 2: 9.02e-3, 3: 4.31e-3, 4: 4.31e-3}
ENCODER_LSB = 2.0 * math.pi / 2 ** 17
TAXEL_LSB, TAXEL_RANGE = 1.0 / 25.5, 10.0
REACH = 0.30 + 0.30 + 0.03
PHYSICAL_RANGES = {
    **{f"tau_J_{i}": (-FULL_SCALE[i], FULL_SCALE[i]) for i in JOINTS},
    **{f"tau_m_{i}": (-50.0, 50.0) for i in JOINTS},            # a PD of K_P 2000 N m/rad saturating at 25 mrad
    **{f"theta_{i}": (-math.pi - 0.05, math.pi + 0.05) for i in JOINTS},   # a turn, and the springs' deflection
    **{f"taxel_{k}": (0.0, TAXEL_RANGE) for k in range(1, 61)},
    **{f"{goal}Q{i}": (-math.pi, math.pi) for goal in ("Hold", "MoveTo", "Trajectory") for i in JOINTS},
    "MoveToDuration": (0.0, 60.0), "SurfaceForce": (0.0, 50.0), "SurfaceSpeed": (0.0, 1.0),
    **{f"Force{a}": (-100.0, 100.0) for a in "XYZ"},
    **{f"Location{a}": (-REACH, REACH) for a in "XYZ"},
    "StiffnessObject": (0.0, 1.0e6),                              # up to aluminium's
    "StiffnessTotal": (0.0, 106.2 / 0.170 ** 2),                  # the series stiffness stays below k_r
    "StiffnessConfidence": (0.0, 1.0),
}
SENSOR_RESOLUTION = {**{f"tau_J_{i}": TORQUE_LSB[i] for i in JOINTS}, **{f"theta_{i}": ENCODER_LSB for i in JOINTS},
                     **{f"taxel_{k}": TAXEL_LSB for k in range(1, 61)}}
EXPECTED_CLASS = {
    "EStop": "estop_sync", "Sync": "estop_sync", "TorqueCommand": "command",
    "JointTorques": "sensor", "MotorAngles": "sensor", "SkinTaxels1": "sensor", "SkinTaxels2": "sensor",
    "GoalEnable": "goal", "GoalHold": "goal", "GoalMoveTo": "goal", "GoalTrajectory": "goal",
    "GoalSurfaceFollow": "goal",
    "ContactEvent": "report", "ContactEventValue": "report", "ContactForce": "report", "ContactLocation": "report",
    "StiffnessEstimate": "report", "ControllerMode": "report", "Heartbeat": "report", "SensorFrameStatus": "report",
    "Version": "report",
}
ONE_KHZ = {"Sync", "TorqueCommand", "JointTorques", "MotorAngles", "Heartbeat"}
SKIN = ("SkinTaxels1", "SkinTaxels2")


def signal(name: str):
    (found,) = [s for m in (*MAIN.messages, *DIAG.messages) for s in m.signals if s.name == name]
    return found


def test_ids_are_ordered_by_priority_class():
    assert {m.name for m in MAIN.messages} == set(EXPECTED_CLASS)
    order = [name for name, _, _ in PRIORITY_CLASSES]
    ranks = [order.index(EXPECTED_CLASS[m.name]) for m in sorted(MAIN.messages, key=lambda m: m.frame_id)]
    assert ranks == sorted(ranks)
    assert all(priority_class(m.frame_id) == EXPECTED_CLASS[m.name] for m in MAIN.messages)
    assert all(not m.is_extended_frame and m.frame_id < 0x800 for m in MAIN.messages)


def test_the_1_khz_traffic_is_can_fd_with_bit_rate_switch_and_the_skin_comes_at_100_hz():
    assert {m.name for m in MAIN.messages if m.cycle_time == 1} == ONE_KHZ
    for name in ("TorqueCommand", "JointTorques", "MotorAngles", *SKIN):
        message = MAIN.get_message_by_name(name)
        assert message.is_fd and str(dbc_attribute(message, "CANFD_BRS")) == "1"
    assert MAIN.dbc.attributes["BaudrateCANFD"].value == DATA
    skin = [MAIN.get_message_by_name(name) for name in SKIN]
    assert [m.cycle_time for m in skin] == [10, 10]
    offsets = [int(dbc_attribute(m, "GenMsgStartDelayTime")) for m in skin]
    assert offsets[0] != offsets[1]                           # the two halves never share a step
    carried = [s.name for m in skin for s in m.signals if dbc_attribute(s, "E2ERole") == "None"]
    assert carried == [f"taxel_{k}" for k in range(1, 61)]    # all 60, in order, once


@pytest.mark.parametrize("name", sorted(PHYSICAL_RANGES))
def test_range_covers_the_physical_range(name):
    low, high = PHYSICAL_RANGES[name]
    found = signal(name)
    assert found.minimum <= low and high <= found.maximum, (found.minimum, found.maximum, low, high)


@pytest.mark.parametrize("name", sorted(SENSOR_RESOLUTION))
def test_sensor_resolution_is_ten_times_finer_than_the_sensor(name):
    assert abs(signal(name).scale) <= SENSOR_RESOLUTION[name] / 10 * (1 + 1e-9)


def test_every_sensor_signal_has_a_resolution_requirement():
    carried = {s.name for m in MAIN.messages if EXPECTED_CLASS[m.name] == "sensor" for s in m.signals
               if dbc_attribute(s, "E2ERole") == "None"}
    assert carried == set(SENSOR_RESOLUTION)


def test_commands_and_sensor_frames_carry_counter_and_checksum():
    ids = {}
    for name in ("EStop", "TorqueCommand", "JointTorques", "MotorAngles", *SKIN):
        layout = e2e_layout(MAIN.get_message_by_name(name))
        assert layout.protected and layout.counter_index is not None and layout.crc_byte == layout.length - 1
        ids[name] = layout.data_id
    others = {e2e_layout(m).data_id for robot in ("tendril", "octarm") for m in load_database(robot).messages}
    assert len(set(ids.values())) == len(ids) and not set(ids.values()) & (others - {0})  # no frame passes for another


def test_main_bus_load_table():
    """CAN FD at 1 Mbit/s arbitration and 5 Mbit/s data: worst-case stuffing, spontaneous messages at their
    fastest, stays under 70 % with the skin on the same bus. At 2 Mbit/s data, or on classic CAN, it does not fit;
    a skin channel of its own would free under 3 %."""
    cyclic = bus_load(MAIN.messages, ARBITRATION, DATA)
    with_spontaneous = bus_load(MAIN.messages, ARBITRATION, DATA, spontaneous=True)
    assert cyclic < with_spontaneous < 0.70, (cyclic, with_spontaneous)
    assert bus_load(MAIN.messages, ARBITRATION, 2_000_000, spontaneous=True) > 0.70
    loads = message_loads(MAIN.messages, ARBITRATION, DATA, spontaneous=True)
    assert sum(loads[name] for name in SKIN) < 0.03
    # Classic CAN: four 18-bit torques, four 24-bit angles and four 20-bit commands with four brake bits, each with
    # a counter and a CRC-8, take 2 + 2 + 2 eight-byte frames a millisecond; with SYNC and the heartbeat the 1 kHz
    # traffic alone needs more than the bus.
    classic = (2 + 2 + 2 + 1) * worst_case_classic_bits(8) + worst_case_classic_bits(1)
    assert classic / ARBITRATION / 1e-3 > 1.0


def test_the_1_khz_plant_burst_with_a_skin_frame_arrives_before_the_dut_phase():
    burst = sum(worst_case_duration(MAIN.get_message_by_name(n), ARBITRATION, DATA)
                for n in ("Sync", "JointTorques", "MotorAngles", "SkinTaxels1"))
    assert burst <= 0.5e-3


def test_goals_come_from_the_dbc_attributes():
    goals = goal_messages("arm")
    assert {g: set(m.parameters) for g, m in goals.items()} == {
        "estop": set(), "enable": set(), "hold": {"q"}, "move_to": {"q", "duration"}, "trajectory": {"q"},
        "surface_follow": {"force", "speed", "direction"}}
    q = [0.1, -0.4, 0.25, 1.5]
    hold = goals["hold"].data_values({"q": q})
    assert [hold[f"HoldQ{i}"] for i in JOINTS] == pytest.approx(q, abs=1e-5)
    assert goals["trajectory"].streamed and goals["trajectory"].cycle_ns == 10_000_000
    follow = goals["surface_follow"].data_values({"force": 5.0, "speed": 0.02, "direction": [0.0, 1.0, 0.0]})
    assert (follow["SurfaceForce"], follow["SurfaceSpeed"], follow["SurfaceDirectionY"]) == (5.0, 0.02, 1.0)
    with pytest.raises(GoalError, match="takes 4 value"):
        goals["hold"].data_values({"q": [0.1, 0.2]})


def test_the_reports_speak_the_robots_and_the_materials_names():
    """The contact link's value table is the robot description's sites; the stiffness classes are the plan
    materials (paper 2's five) and MODELS.md §5's "rigid"."""
    sites = find_robot("arm").sites
    for message, name in (("ContactForce", "ForceLink"), ("ContactLocation", "LocationLink")):
        choices = MAIN.get_message_by_name(message).get_signal_by_name(name).choices
        assert [str(choices[k]) for k in sorted(choices)] == ["none", *sites]
    classes = MAIN.get_message_by_name("StiffnessEstimate").get_signal_by_name("StiffnessClass").choices
    paper = [name for name, material in materials().items() if "stiffening" not in material]
    assert [str(classes[k]) for k in sorted(classes)] == [*paper, "rigid", "unknown"]
    force = MAIN.get_message_by_name("ContactForce")
    assert {s.unit for s in force.signals if s.name.startswith("Force") and len(s.name) == 6} == {"N"}
    assert force.get_signal_by_name("ForceUnobservable").length == 1   # F2y is a flag, never a number
    assert signal("ForceCondition").is_float


def test_diag_carries_every_arm_detector_and_the_external_torques():
    assert diag_signals("arm") == {"torque": "Torque", "torque_rate": "TorqueRate", "mo": "Mo"}
    assert (signal("Torque").unit, signal("TorqueRate").unit, signal("Mo").unit) == ("N.m", "N.m/s", "N.m")
    assert [signal(f"TauExt{i}").unit for i in JOINTS] == ["N.m"] * 4
    assert bus_load(DIAG.messages, ARBITRATION, 4_000_000) < 0.5


def test_robot_description_mapping_and_sensors_fit_the_contract(built_fmus):
    robot = find_robot("arm")
    assert robot.fmu == "Arm" and robot.contract == "arm" and robot.sites == ("upper_arm", "forearm")
    assert robot.default_site == "forearm" and robot.bus.fd and robot.bus.data_bitrate == DATA
    mapping = load_mapping("arm", robot.mapping, robot.contract)
    sensors = load_sensor_spec("arm", robot.sensors)
    measured = {f"tau_J_{i}" for i in JOINTS} | {f"theta_{i}" for i in JOINTS} | {f"taxel_{k}" for k in range(1, 61)}
    assert set(sensors.channels) == measured
    assert {v for m in mapping.sensors for v in m.signals.values()} == measured
    assert [m.message for m in mapping.actuators] == ["TorqueCommand"]
    assert mapping.hold == {}
    assert mapping.set_to == {**{f"tau_m_{i}": 0.0 for i in JOINTS}, **{f"brake_{i}": 1.0 for i in JOINTS}}
    from harness.plant import Plant, find_fmu
    with Plant(find_fmu("Arm")) as plant:
        assert mapping.variables() <= set(plant.names("input")) | set(plant.names("output"))
