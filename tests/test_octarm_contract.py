"""The OctArm's bus contract (buscontract/dbc/octarm.dbc and octarm_diag.dbc) against MODELS.md §4b and DESIGN.md:
priority classes, ranges and resolutions, E2E protection, CAN FD framing, the goals, and the main-bus load table
that makes CAN FD necessary; and the robot description, mapping and sensors around it. The rules every contract
keeps (bit fields, not-available values, units, send types) are in test_buscontract_dbc.py."""
from __future__ import annotations

import math

import pytest

from buscontract.contract import PRIORITY_CLASSES, dbc_attribute, diag_signals, load_database, priority_class
from buscontract.e2e import e2e_layout
from buscontract.frame_bits import bus_load, message_loads, worst_case_classic_bits, worst_case_duration
from buscontract.goals import GoalError, goal_messages
from harness.bus.mapping import load_mapping
from harness.robot import find_robot
from harness.sensors.chain import load_sensor_spec

MAIN = load_database("octarm")
DIAG = load_database("octarm", diag=True)
ARBITRATION, DATA = 1_000_000, 5_000_000

# MODELS.md §4b: L0 = 0.30 m, b = L0/cos 70° = 0.877 m (a muscle's length stays inside (0, b), and below
# b/sqrt(3) = 0.506 m under any pressure); p_max = 700 kPa, sigma_p = 0.5 kPa; encoders swept 10-100 um.
L0, FIBER = 0.30, 0.30 / math.cos(math.radians(70.0))
P_MAX, SIGMA_P = 700e3, 500.0
PHYSICAL_RANGES = {
    **{f"dL_{i}": (-0.25, FIBER / math.sqrt(3.0) - L0 + 0.05) for i in range(1, 10)},
    **{f"p_{i}": (-3 * SIGMA_P, P_MAX + 3 * SIGMA_P) for i in range(1, 10)},
    **{f"p_cmd_{i}": (0.0, P_MAX) for i in range(1, 10)},
    **{f"HoldTheta{axis}{j}": (-math.pi, math.pi) for axis in "XY" for j in (1, 2, 3)},
    **{f"HoldLength{j}": (0.0, 0.6) for j in (1, 2, 3)},
    "CircumnutationBend": (0.0, math.pi), "CircumnutationPeriod": (0.1, 60.0), "MoveToDuration": (0.0, 60.0),
    **{name: (-1.6, 1.6) for name in ("MapX", "MapY", "MapZ")},  # three sections of at most 0.506 m
}
SWEPT_RESOLUTION = {**{f"dL_{i}": 10e-6 for i in range(1, 10)}, **{f"p_{i}": SIGMA_P for i in range(1, 10)}}
EXPECTED_CLASS = {
    "EStop": "estop_sync", "Sync": "estop_sync", "PressureCommand": "command",
    "MuscleLengths": "sensor", "MusclePressures": "sensor",
    "GoalEnable": "goal", "GoalHold": "goal", "GoalMoveTo": "goal", "GoalCircumnutation": "goal", "GoalTap": "goal",
    "ContactEvent": "report", "ContactEventValue": "report", "ObstacleMapEntry": "report",
    "ControllerMode": "report", "Heartbeat": "report", "SensorFrameStatus": "report", "Version": "report",
}
ONE_KHZ = {"Sync", "PressureCommand", "MuscleLengths", "MusclePressures", "Heartbeat"}


def signal(name: str):
    (found,) = [s for m in (*MAIN.messages, *DIAG.messages) for s in m.signals if s.name == name]
    return found


def test_ids_are_ordered_by_priority_class():
    assert {m.name for m in MAIN.messages} == set(EXPECTED_CLASS)
    order = [name for name, _, _ in PRIORITY_CLASSES]
    ranks = [order.index(EXPECTED_CLASS[m.name]) for m in sorted(MAIN.messages, key=lambda m: m.frame_id)]
    assert ranks == sorted(ranks)
    assert all(priority_class(m.frame_id) == EXPECTED_CLASS[m.name] for m in MAIN.messages)


def test_the_1_khz_traffic_is_can_fd_with_bit_rate_switch():
    assert {m.name for m in MAIN.messages if m.cycle_time == 1} == ONE_KHZ
    for name in ("PressureCommand", "MuscleLengths", "MusclePressures"):
        message = MAIN.get_message_by_name(name)
        assert message.is_fd and str(dbc_attribute(message, "CANFD_BRS")) == "1" and message.length in (20, 24)
    assert all(not m.is_extended_frame and m.frame_id < 0x800 for m in MAIN.messages)
    assert MAIN.dbc.attributes["BaudrateCANFD"].value == DATA


@pytest.mark.parametrize("name", sorted(PHYSICAL_RANGES))
def test_range_covers_the_physical_range(name):
    low, high = PHYSICAL_RANGES[name]
    found = signal(name)
    assert found.minimum <= low and high <= found.maximum, (found.minimum, found.maximum, low, high)


@pytest.mark.parametrize("name", sorted(SWEPT_RESOLUTION))
def test_sensor_resolution_is_ten_times_finer_than_the_sensor(name):
    assert abs(signal(name).scale) <= SWEPT_RESOLUTION[name] / 10 * (1 + 1e-9)


def test_commands_and_sensor_frames_carry_counter_and_checksum():
    ids = {}
    for name in ("EStop", "PressureCommand", "MuscleLengths", "MusclePressures"):
        layout = e2e_layout(MAIN.get_message_by_name(name))
        assert layout.protected and layout.counter_index is not None and layout.crc_byte == layout.length - 1
        ids[name] = layout.data_id
    tendril_ids = {e2e_layout(m).data_id for m in load_database("tendril").messages} - {0}
    assert len(set(ids.values())) == len(ids) and not set(ids.values()) & tendril_ids  # no frame passes for another


def test_main_bus_load_table():
    """CAN FD at 1 Mbit/s arbitration and 5 Mbit/s data: worst-case stuffing, spontaneous messages at their
    fastest, stays under 70 %. At 2 Mbit/s data, or on classic CAN at 1 Mbit/s, the same traffic does not fit."""
    cyclic = bus_load(MAIN.messages, ARBITRATION, DATA)
    with_spontaneous = bus_load(MAIN.messages, ARBITRATION, DATA, spontaneous=True)
    assert cyclic < with_spontaneous < 0.70, (cyclic, with_spontaneous)
    assert bus_load(MAIN.messages, ARBITRATION, 2_000_000, spontaneous=True) > 0.70
    # Classic CAN: the 9 lengths (19 bits), 9 pressures and 9 commands (16 bits each) with a counter and CRC-8 per
    # 8-byte frame take 4 + 3 + 3 frames per ms, and SYNC and the heartbeat two more: over the whole bus.
    classic = (4 + 3 + 3 + 1) * worst_case_classic_bits(8) + worst_case_classic_bits(1)
    assert classic / ARBITRATION / 1e-3 > 1.0
    loads = message_loads(MAIN.messages, ARBITRATION, DATA, spontaneous=True)
    assert max(loads, key=loads.get) in ("MuscleLengths", "Sync")


def test_the_1_khz_plant_burst_arrives_before_the_dut_phase():
    burst = sum(worst_case_duration(MAIN.get_message_by_name(n), ARBITRATION, DATA)
                for n in ("Sync", "MuscleLengths", "MusclePressures"))
    assert burst <= 0.5e-3


def test_goals_come_from_the_dbc_attributes():
    goals = goal_messages("octarm")
    assert {g: set(m.parameters) for g, m in goals.items()} == {
        "estop": set(), "enable": set(), "hold": {"theta", "length"}, "move_to": {"theta", "length", "duration"},
        "circumnutation": {"bend", "period", "direction"}, "tap": {"depth", "period", "count"}}
    bend = [0.1, -0.2, 0.0, 0.3, 0.25, 0.0]
    hold = goals["hold"].data_values({"theta": bend})
    assert [hold[f"HoldTheta{a}{j}"] for j in (1, 2, 3) for a in "XY"] == pytest.approx(bend, abs=1e-5)
    assert [hold[f"HoldLength{j}"] for j in (1, 2, 3)] == [0.0, 0.0, 0.0]  # 0: the DUT's nominal extension
    lengths = goals["move_to"].data_values({"theta": bend, "length": [0.35, 0.36, 0.37], "duration": 2.0})
    assert [lengths[f"MoveToLength{j}"] for j in (1, 2, 3)] == pytest.approx([0.35, 0.36, 0.37], abs=1e-5)
    with pytest.raises(GoalError, match="takes 6 value"):
        goals["hold"].data_values({"theta": [0.1, 0.2]})


def test_diag_carries_every_continuum_detector_of_the_octarm():
    assert diag_signals("octarm") == {"lp": "Lp", "lvn_raw": "LvnRaw", "lvn": "Lvn", "dim": "Dim", "mo": "Mo"}
    assert signal("Lp").unit == "Pa"
    assert bus_load(DIAG.messages, ARBITRATION, 4_000_000) < 0.5


def test_robot_description_mapping_and_sensors_fit_the_contract(built_fmus):
    robot = find_robot("octarm")
    assert robot.fmu == "OctArm" and robot.contract == "octarm" and robot.sites == ("section_1", "section_2", "tip")
    assert robot.bus.fd and robot.bus.data_bitrate == DATA
    mapping = load_mapping("octarm", robot.mapping, robot.contract)
    sensors = load_sensor_spec("octarm", robot.sensors)
    measured = {f"dL_{i}" for i in range(1, 10)} | {f"p_{i}" for i in range(1, 10)}
    assert set(sensors.channels) == measured
    assert all(sensors.channels[f"dL_{i}"].settings["resolution"] == 25e-6 for i in range(1, 10))
    assert all(sensors.channels[f"p_{i}"].settings["noise"] == SIGMA_P for i in range(1, 10))
    assert [m.message for m in mapping.sensors] == ["MuscleLengths", "MusclePressures"]
    assert [m.message for m in mapping.actuators] == ["PressureCommand"]
    assert mapping.hold == {f"p_cmd_{i}": f"p_{i}" for i in range(1, 10)}  # the regulators hold what they have
    from harness.plant import Plant, find_fmu
    with Plant(find_fmu("OctArm")) as plant:
        assert mapping.variables() <= set(plant.names("input")) | set(plant.names("output"))


def test_a_pulse_naming_no_site_taps_the_distal_tip(tmp_path):
    from harness.environment import pulse_site
    from harness.plan.schema import PulseImpact
    from harness.robot import RobotError, load_robot

    robot = find_robot("octarm")
    pulse = PulseImpact(t=1.0, duration=0.02, peak_force=0.5, direction=[1.0, 0.0, 0.0])
    assert robot.default_site == "tip" and pulse_site(pulse, robot) == 3
    assert pulse_site(pulse.model_copy(update={"where": "section_1"}), robot) == 1
    assert find_robot("tendril").default_site == "tip"  # no impact_site: the first site
    text = robot.source.read_text().replace('impact_site = "tip"', 'impact_site = "elbow"')
    for name in ("robots", "mappings", "sensors"):
        (tmp_path / name).mkdir()
        if name != "robots":
            (tmp_path / name / "octarm.toml").write_text((robot.source.parents[1] / name / "octarm.toml").read_text())
    (tmp_path / "robots" / "octarm.toml").write_text(text)
    with pytest.raises(RobotError, match=r"impact_site: 'elbow' is not one of the sites \(section_1, section_2, tip\)"):
        load_robot(tmp_path / "robots" / "octarm.toml")
