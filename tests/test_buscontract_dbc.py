"""The Tendril DBC against the contract: priority order of ids, ranges and resolutions against MODELS.md,
not-available values, units, cycle times, E2E protection and the main-bus load. The rules every contract keeps
(bit fields, not-available values, SI units, send types, the detector table) run over every robot's DBCs; the
OctArm's and the arm's own checks are in test_octarm_contract.py and test_arm_contract.py."""

import math
import re

import pytest

from buscontract.codec import signal_layout
from buscontract.contract import PRIORITY_CLASSES, dbc_attribute, diag_signals, load_database, priority_class
from buscontract.goals import GoalError, goal_message_names, goal_messages
from buscontract.frame_bits import bus_load, message_loads, worst_case_duration

MAIN = load_database("tendril")
DIAG = load_database("tendril", diag=True)
ALL_MESSAGES = [*MAIN.messages, *DIAG.messages]
CONTRACTS = ("tendril", "octarm", "arm")
EVERY_CONTRACT_MESSAGE = [(contract, message) for contract in CONTRACTS for diag in (False, True)
                          for message in load_database(contract, diag).messages]

# MODELS.md §3–§4a: s = 0.931 m (box run 0.215 m; allowed 0.2–1.0 m), R = 5 mm, |θ| < 2π, T_max = 222 N,
# σ_T = 0.05 N, encoder q_L swept 10–100 µm; motor positions/commands at least ±40 mm.
S_MIN, S_MAX, R = 0.2, 1.0, 0.005
TENSION_NOISE = 0.05
YEARS_TO_2036 = 36 * 365.25 * 86400.0

#: signal → (lowest, highest) physical value the plant or the contract needs carried
PHYSICAL_RANGES = {
    **{f"dL_{i}": (-2 * R * 2 * math.pi, 2 * R * 2 * math.pi) for i in (1, 2, 3)},  # up to R = 10 mm
    **{f"T_{i}": (-3 * TENSION_NOISE, 222.0 + 3 * TENSION_NOISE) for i in (1, 2, 3)},
    **{f"T_cmd_{i}": (0.0, 222.0) for i in (1, 2, 3)},
    **{f"u_{i}": (-0.040, 0.040) for i in (1, 2, 3)},
    **{f"u_cmd_{i}": (-0.040, 0.040) for i in (1, 2, 3)},
    **{name: (-math.pi, math.pi) for name in ("HoldThetaX", "HoldThetaY", "MoveToThetaX", "MoveToThetaY",
                                              "TrajectoryThetaX", "TrajectoryThetaY")},
    "CircumnutationBend": (0.0, math.pi),
    "CircumnutationPeriod": (0.1, 60.0),  # the sanity run: 0.25 Hz
    "MoveToDuration": (0.0, 60.0),
    "TapDepth": (0.0, 0.5),
    "TapPeriod": (0.05, 60.0),
    **{name: (-S_MAX, S_MAX) for name in ("MapX", "MapY", "MapZ")},  # the tip stays within s of the base
    **{name: (-1.0, 1.0) for name in ("DirectionX", "DirectionY", "DirectionZ",
                                      "DimDirectionX", "DimDirectionY", "DimDirectionZ")},
    "Magnitude": (0.0, 1000.0),
    **{name: (0.0, YEARS_TO_2036) for name in ("SyncTime", "EventTime", "DiagSampleTime")},
    **{name: (0.0, 1000.0) for name in ("Lw", "LvnRaw", "Lvn", "Dim", "Mo")},
}

#: sensor signal → the finest resolution a campaign sweeps (the DBC must be ≥ 10× finer)
SWEPT_RESOLUTION = {
    **{f"dL_{i}": 10e-6 for i in (1, 2, 3)},  # encoder sweep 10–100 µm
    **{f"u_{i}": 10e-6 for i in (1, 2, 3)},  # the same encoder class on the motors
    **{f"T_{i}": TENSION_NOISE for i in (1, 2, 3)},  # load-cell noise 0.05 N
}

#: message → priority class, as DESIGN.md §3 orders them (goals between sensors and reports)
EXPECTED_CLASS = {
    "EStop": "estop_sync", "Sync": "estop_sync",
    "MotorCommand": "command", "TensionCommand": "command",
    "TendonLengths": "sensor", "TendonTensions": "sensor", "MotorPositions": "sensor",
    "GoalEnable": "goal", "GoalHold": "goal", "GoalMoveTo": "goal", "GoalCircumnutation": "goal",
    "GoalTrajectory": "goal", "GoalTap": "goal",
    "ContactEvent": "report", "ContactEventValue": "report", "ObstacleMapEntry": "report",
    "ControllerMode": "report", "Heartbeat": "report", "SensorFrameStatus": "report", "Version": "report",
}
ONE_KHZ = {"Sync", "MotorCommand", "TensionCommand", "TendonLengths", "TendonTensions", "Heartbeat"}
DETECTOR_IDS = ["lw", "lp", "lvn_raw", "lvn", "dim", "mo", "torque", "torque_rate"]
SI_UNITS = {"", "m", "N", "rad", "s", "N.m", "m/s", "Pa", "N/m", "N.m/s"}


def all_signals():
    return [(message, signal) for message in ALL_MESSAGES for signal in message.signals]


def every_contract_signal():
    """(message, signal) over every robot's main and diag DBCs."""
    return [(message, signal) for _, message in EVERY_CONTRACT_MESSAGE for signal in message.signals]


def signal_id(item):
    return f"{item[0].name}.{item[1].name}"


def contract_signal_id(item):
    contract = next(c for c, m in EVERY_CONTRACT_MESSAGE if m is item[0])
    return f"{contract}:{item[0].name}.{item[1].name}"


def test_every_main_message_has_a_priority_class():
    assert {m.name for m in MAIN.messages} == set(EXPECTED_CLASS)


def test_ids_are_ordered_by_priority_class():
    order = [name for name, _, _ in PRIORITY_CLASSES]
    by_id = sorted(MAIN.messages, key=lambda m: m.frame_id)
    ranks = [order.index(EXPECTED_CLASS[m.name]) for m in by_id]
    assert ranks == sorted(ranks), [m.name for m in by_id]
    for message in MAIN.messages:
        assert priority_class(message.frame_id) == EXPECTED_CLASS[message.name]
    assert min(MAIN.messages, key=lambda m: m.frame_id).name == "EStop"


def test_main_bus_is_classic_can_with_11_bit_ids():
    for message in MAIN.messages:
        assert not message.is_extended_frame and not message.is_fd and message.length <= 8
        assert message.frame_id < 0x800


def test_signal_order_is_start_bit_order():
    for _, message in EVERY_CONTRACT_MESSAGE:
        starts = [s.start for s in message.signals]
        assert starts == sorted(starts), message.name


@pytest.mark.parametrize("item", every_contract_signal(), ids=contract_signal_id)
def test_range_is_carried_by_the_bit_field(item):
    message, signal = item
    layout = signal_layout(signal, message.length)
    assert layout.fits_range(), f"[{signal.minimum}, {signal.maximum}] exceeds the {signal.length}-bit field"


@pytest.mark.parametrize("name", sorted(PHYSICAL_RANGES))
def test_range_covers_the_physical_range(name):
    matches = [(m, s) for m, s in all_signals() if s.name == name]
    assert len(matches) == 1, name
    _, signal = matches[0]
    low, high = PHYSICAL_RANGES[name]
    assert signal.minimum <= low and high <= signal.maximum, (signal.minimum, signal.maximum, low, high)
    # the extremes survive encoding within one LSB (floats: within float32 precision)
    for value in (low, high):
        step = abs(signal.scale) if not signal.is_float else abs(value) * 2**-23
        raw = signal.conversion.numeric_scaled_to_raw(value)
        assert abs(signal.conversion.raw_to_scaled(raw, False) - value) <= step


def test_length_changes_do_not_depend_on_the_inserted_length():
    """The encoders read L_i - s = -R u_i.theta: the same range serves the box run (s = 0.215 m) and s = 0.931 m."""
    lengths = MAIN.get_message_by_name("TendonLengths").signals[0]
    assert lengths.unit == "m" and lengths.offset == 0
    assert lengths.minimum <= -R * 2 * math.pi and R * 2 * math.pi <= lengths.maximum


@pytest.mark.parametrize("name", sorted(SWEPT_RESOLUTION))
def test_sensor_resolution_is_ten_times_finer_than_the_sweep(name):
    signal = next(s for _, s in all_signals() if s.name == name)
    assert abs(signal.scale) <= SWEPT_RESOLUTION[name] / 10 * (1 + 1e-9), (signal.scale, SWEPT_RESOLUTION[name])


def test_every_sensor_signal_has_a_resolution_requirement():
    sensor_signals = {s.name for m in MAIN.messages if EXPECTED_CLASS[m.name] == "sensor" for s in m.signals
                      if dbc_attribute(s, "E2ERole") == "None"}
    assert sensor_signals == set(SWEPT_RESOLUTION)


NA_RAW = re.compile(r"Not available: raw 0x([0-9A-F]+)")


@pytest.mark.parametrize("item", every_contract_signal(), ids=contract_signal_id)
def test_not_available_value_is_documented_and_outside_the_range(item):
    message, signal = item
    comment = signal.comment or ""
    layout = signal_layout(signal, message.length)
    if signal.is_float:
        assert "Not available: NaN." in comment and math.isnan(layout.not_available)
        return
    match = NA_RAW.search(comment)
    if match is None:
        assert "No not-available value (" in comment and layout.not_available is None, comment
        assert signal.length == 1 or dbc_attribute(signal, "E2ERole") != "None" \
            or signal.name in ("HeartbeatSyncCounter", "DiagSyncCounter"), signal.name
        return
    pattern = int(match.group(1), 16)
    expected = (1 << (signal.length - 1)) if signal.is_signed else (1 << signal.length) - 1
    assert pattern == expected, f"{signal.name}: documented 0x{pattern:X}, rule says 0x{expected:X}"
    assert layout.not_available == (pattern - (1 << signal.length) if signal.is_signed else pattern)
    na_physical = layout.physical(layout.not_available)
    assert not signal.minimum <= na_physical <= signal.maximum
    if signal.choices:
        assert layout.not_available not in signal.choices


@pytest.mark.parametrize("item", every_contract_signal(), ids=contract_signal_id)
def test_units_are_si(item):
    assert (item[1].unit or "") in SI_UNITS


@pytest.mark.parametrize("contract", CONTRACTS)
def test_detector_value_table_is_the_design_list(contract):
    detector = load_database(contract).get_message_by_name("ContactEventValue").get_signal_by_name("Detector")
    assert [str(detector.choices[i]) for i in sorted(detector.choices)] == DETECTOR_IDS
    assert sorted(detector.choices) == list(range(len(DETECTOR_IDS)))


def test_every_goal_has_its_message():
    goals = goal_message_names("tendril")
    assert set(goals) == {"enable", "hold", "move_to", "circumnutation", "trajectory", "tap", "estop"}
    for goal, name in goals.items():
        message = MAIN.get_message_by_name(name)
        assert EXPECTED_CLASS[message.name] == ("estop_sync" if goal == "estop" else "goal")


def test_goal_parameters_come_from_the_dbc_attributes():
    goals = goal_messages("tendril")
    assert {g: set(m.parameters) for g, m in goals.items()} == {
        "estop": set(), "enable": set(), "hold": {"theta"}, "move_to": {"theta", "duration"},
        "circumnutation": {"bend", "period", "direction"}, "trajectory": {"theta"},
        "tap": {"depth", "period", "count"}}
    tap = goals["tap"].data_values({"depth": 0.1, "period": 0.5})
    assert tap == {"TapOn": 1.0, "TapDepth": 0.1, "TapPeriod": 0.5, "TapCount": 0.0}   # TapOn fixed, count default
    assert goals["circumnutation"].data_values({"bend": 0.9, "period": 4.0, "direction": "clockwise"})[
        "CircumnutationDirection"] == 1.0
    assert goals["trajectory"].streamed and goals["trajectory"].cycle_ns == 10_000_000
    assert not goals["hold"].streamed and not goals["estop"].streamed and goals["estop"].cycle_ns == 100_000_000
    assert goals["trajectory"].row_values([0.1, 0.2]) == {"theta": [0.1, 0.2]}
    for values, message in (({"theta": [0.1]}, "takes 2 value"), ({"duration": 1.0, "theta": [0, 0]}, "no parameter"),
                            ({}, "required"), ({"theta": [4.0, 0.0]}, "outside")):
        with pytest.raises(GoalError, match=message):
            goals["hold"].data_values(values)
    with pytest.raises(GoalError, match="is not one of"):
        goals["circumnutation"].data_values({"bend": 0.9, "period": 4.0, "direction": "sideways"})


def test_diag_signals_come_from_the_dbc_attributes():
    assert diag_signals("tendril") == {"lw": "Lw", "lvn_raw": "LvnRaw", "lvn": "Lvn", "dim": "Dim", "mo": "Mo"}


def test_cycle_times_and_send_types():
    for _, message in EVERY_CONTRACT_MESSAGE:
        send_type = dbc_attribute(message, "GenMsgSendType")
        if send_type in ("Cyclic", "CyclicIfActive", "CyclicAndSpontaneous"):
            assert message.cycle_time, message.name
        else:
            assert send_type == "SpontaneousWithDelay" and not message.cycle_time, message.name
        if "Spontaneous" in send_type:
            assert dbc_attribute(message, "GenMsgDelayTime") > 0, message.name
    assert {m.name for m in MAIN.messages if m.cycle_time == 1} == ONE_KHZ
    assert MAIN.get_message_by_name("MotorPositions").cycle_time == 10
    assert MAIN.get_message_by_name("GoalTrajectory").cycle_time == 10


def test_commands_carry_counter_and_checksum_with_distinct_data_ids():
    protected = {}
    for message in MAIN.messages:
        roles = [dbc_attribute(s, "E2ERole") for s in message.signals]
        if "Crc" in roles:
            protected[message.name] = dbc_attribute(message, "E2EDataId")
            assert roles.count("Counter") == 1
            assert message.signals[roles.index("Crc")].start == 8 * (message.length - 1)
    assert {"EStop", "MotorCommand", "TensionCommand", "TendonLengths", "TendonTensions",
            "MotorPositions"} <= set(protected)
    assert len(set(protected.values())) == len(protected) and 0 not in protected.values()


def test_position_and_tension_commands_are_alternatives():
    assert dbc_attribute(MAIN.get_message_by_name("MotorCommand"), "ExclusiveGroup") == "actuation"
    assert dbc_attribute(MAIN.get_message_by_name("TensionCommand"), "ExclusiveGroup") == "actuation"


def test_main_bus_load_is_under_70_percent_at_1_mbit():
    cyclic = bus_load(MAIN.messages, 1_000_000)
    with_spontaneous = bus_load(MAIN.messages, 1_000_000, spontaneous=True)
    one_khz = sum(load for name, load in message_loads(MAIN.messages, 1_000_000).items() if name in ONE_KHZ)
    assert one_khz < cyclic < with_spontaneous < 0.70, (one_khz, cyclic, with_spontaneous)
    # both actuation messages at once would not fit: that is why they are exclusive
    assert cyclic + worst_case_duration(MAIN.get_message_by_name("TensionCommand"), 1e6) / 1e-3 > 0.70


def test_the_1_khz_plant_burst_arrives_before_the_dut_phase():
    burst = sum(worst_case_duration(MAIN.get_message_by_name(n), 1e6) for n in ("Sync", "TendonLengths",
                                                                                 "TendonTensions"))
    assert burst <= 0.5e-3  # dut_phase default 0.5 ms


def test_diag_fits_its_own_channel():
    assert bus_load(DIAG.messages, 1_000_000, 4_000_000) < 0.5
    assert str(dbc_attribute(DIAG.get_message_by_name("DetectorOutputs"), "CANFD_BRS")) == "1"
