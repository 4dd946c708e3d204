"""The plant-side nodes driven by the signal mapping: sensor frames at their DBC cycles, decodable by cantools;
dropout as the not-available value; commands checked (counter, checksum, length) before they reach the plant;
the command-timeout safe state; and mapping files that do not fit the contract rejected with a clear message."""
from __future__ import annotations

import math

import can
import pytest

from buscontract.codec import codecs_for
from buscontract.contract import load_database
from buscontract.e2e import E2ESender
from harness.robot import find_robot
from harness.bus.mapping import MappingError, parse_mapping
from harness.bus.network import LockstepNetwork
from harness.bus.plant_nodes import ActuatorReceiver, SensorPublisher

MS = 1_000_000
CHANNELS = ["dL_1", "dL_2", "dL_3", "T_1", "T_2", "T_3", "u_1", "u_2", "u_3"]
INPUTS = ["u_cmd_1", "u_cmd_2", "u_cmd_3", "T_cmd_1", "T_cmd_2", "T_cmd_3"]
OUTPUTS = ["u_1", "u_2", "u_3", "T_1", "T_2", "T_3"]
DB = load_database("tendril")


@pytest.fixture
def rig():
    network = LockstepNetwork()
    return network, network.attach("plant"), network.attach("dut")


def test_sensor_frames_at_their_cycles_decode_with_cantools(rig):
    network, plant_bus, dut_bus = rig
    values = [1e-3, -2.5e-4, -7.5e-4, 10.0, 5.0, 5.0, 2e-3, -1e-3, -1e-3]
    publisher = SensorPublisher(plant_bus, find_robot("tendril").signal_mapping(), CHANNELS, values)
    frames = []
    for step in range(30):
        network.advance(step * MS)
        publisher.step(step * MS)
        values[0] = 1e-3 + step * 1e-6
        network.advance(step * MS + 900_000)
        frames += dut_bus.drain()
    by_name = {}
    for frame in frames:
        by_name.setdefault(DB.get_message_by_frame_id(frame.arbitration_id).name, []).append(frame)
    assert len(by_name["TendonLengths"]) == 30 and len(by_name["TendonTensions"]) == 30
    assert len(by_name["MotorPositions"]) == 3  # 10 ms cycle, 5 ms start delay: steps 5, 15, 25
    last = DB.decode_message("TendonLengths", bytes(by_name["TendonLengths"][-1].data))
    assert last["dL_1"] == pytest.approx(1e-3 + 28e-6, abs=5e-7) and last["dL_2"] == pytest.approx(-2.5e-4, abs=5e-7)
    counters = [DB.decode_message("TendonTensions", bytes(f.data))["TendonTensionsCounter"]
                for f in by_name["TendonTensions"]]
    assert counters == [n % 16 for n in range(30)]
    tensions = DB.decode_message("TendonTensions", bytes(by_name["TendonTensions"][0].data))
    assert tensions["T_1"] == pytest.approx(10.0, abs=2.5e-3)


def test_dropout_sends_the_not_available_value_with_valid_e2e(rig):
    network, plant_bus, dut_bus = rig
    values = [1e-3, math.nan, -7.5e-4, 10.0, 5.0, 5.0, 0.0, 0.0, 0.0]
    publisher = SensorPublisher(plant_bus, find_robot("tendril").signal_mapping(), CHANNELS, values)
    publisher.step(0)
    network.advance(MS)
    lengths = next(m for m in dut_bus.drain() if m.arbitration_id == 0x200)
    codec = codecs_for("tendril")["TendonLengths"]
    raws = codec.decode_raw(bytes(lengths.data))
    assert raws[1] == codec.not_available[1] and raws[0] == 1000
    from buscontract.e2e import E2EChecker, FrameStatus
    assert E2EChecker(codec).check(bytes(lengths.data)).status is FrameStatus.OK


def command(sender: E2ESender, values) -> can.Message:
    return can.Message(arbitration_id=sender.codec.frame_id, data=sender.encode(values), is_extended_id=False)


def make_receiver(dut_bus_name, network, actuation=0.0):
    inputs = [0.0] * len(INPUTS)
    outputs = [0.004, -0.002, -0.002, 9.0, 6.0, 6.0]
    plant_bus = network.attach(dut_bus_name)
    receiver = ActuatorReceiver(plant_bus, find_robot("tendril").signal_mapping(), {"actuation": actuation}, INPUTS, inputs,
                                OUTPUTS, outputs)
    return receiver, inputs, outputs


def test_valid_commands_reach_the_plant_and_bad_ones_are_rejected():
    network = LockstepNetwork()
    dut = network.attach("dut")
    receiver, inputs, _ = make_receiver("plant", network)
    sender = E2ESender(codecs_for("tendril")["MotorCommand"])
    dut.send(command(sender, [0.001, -0.0005, -0.0005]))
    network.advance(MS)
    receiver.step(MS)
    assert inputs[:3] == pytest.approx([0.001, -0.0005, -0.0005], abs=5e-7)
    corrupted = command(sender, [0.02, 0.02, 0.02])
    corrupted.data[0] ^= 0x01
    frozen = command(sender, [0.001, 0.001, 0.001])
    sender.counter = (sender.counter - 1) % 16
    repeat = command(sender, [0.03, 0.03, 0.03])
    short = can.Message(arbitration_id=0x100, data=bytes(5), is_extended_id=False)
    other = can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False)
    for message in (corrupted, frozen, repeat, short, other):
        dut.send(message)
    network.advance(3 * MS)
    receiver.step(3 * MS)
    assert inputs[:3] == pytest.approx([0.001, 0.001, 0.001], abs=5e-7)  # only `frozen` (a fresh counter) passed
    assert receiver.rejected == {("MotorCommand", "corrupted"): 1, ("MotorCommand", "frozen"): 1,
                                 ("MotorCommand", "wrong_length"): 1}
    assert receiver.lost == {"MotorCommand": 1}  # the corrupted frame used up a counter value
    assert inputs[3:] == [0.0, 0.0, 0.0]  # tension inputs untouched in position mode


def test_command_timeout_holds_the_plant_then_resumes():
    network = LockstepNetwork()
    dut = network.attach("dut")
    receiver, inputs, outputs = make_receiver("plant", network)
    sender = E2ESender(codecs_for("tendril")["MotorCommand"])
    for step in range(1, 10):
        if step <= 4:
            dut.send(command(sender, [0.001, 0.0, 0.0]))
        network.advance(step * MS)
        receiver.step(step * MS)
        if step <= 6:
            assert not receiver.in_safe_state, step
    assert receiver.in_safe_state and receiver.command_timeouts == 1
    assert inputs[:3] == outputs[:3]   # motors held where they are
    dut.send(command(sender, [0.002, 0.0, 0.0]))
    network.advance(10 * MS)
    receiver.step(10 * MS)
    assert not receiver.in_safe_state and inputs[0] == pytest.approx(0.002, abs=5e-7)


def test_the_arms_safe_state_cuts_the_torques_and_engages_the_brakes_until_a_command_releases_them():
    """A `set` safe state (the arm's mapping): constants, not plant outputs; valid commands take over again."""
    network = LockstepNetwork()
    dut = network.attach("dut")
    names = [f"tau_m_{i}" for i in range(1, 5)] + [f"brake_{i}" for i in range(1, 5)]
    inputs = [0.0] * len(names)
    receiver = ActuatorReceiver(network.attach("plant"), find_robot("arm").signal_mapping(), {}, names, inputs,
                                ["tau_J_1"], [1.2])
    sender = E2ESender(codecs_for("arm")["TorqueCommand"])
    driving = [2.5, -1.0, 0.5, 1.2, 0.0, 0.0, 0.0, 0.0]
    frame = lambda values: can.Message(arbitration_id=sender.codec.frame_id, data=sender.encode(values),
                                       is_extended_id=False, is_fd=True, bitrate_switch=True)
    for step in range(1, 8):
        if step <= 2:
            dut.send(frame(driving))
        network.advance(step * MS)
        receiver.step(step * MS)
        if step <= 4:
            assert inputs == pytest.approx(driving, abs=1e-4) and not receiver.in_safe_state, step
    assert receiver.in_safe_state and receiver.command_timeouts == 1
    assert inputs == [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]   # safe torque off, every brake engaged
    dut.send(frame(driving))
    network.advance(8 * MS)
    receiver.step(8 * MS)
    assert not receiver.in_safe_state and inputs == pytest.approx(driving, abs=1e-4)


def test_tension_mode_listens_to_tension_commands_only():
    network = LockstepNetwork()
    dut = network.attach("dut")
    receiver, inputs, _ = make_receiver("plant", network, actuation=1.0)
    dut.send(command(E2ESender(codecs_for("tendril")["MotorCommand"]), [0.001, 0.0, 0.0]))
    dut.send(command(E2ESender(codecs_for("tendril")["TensionCommand"]), [12.0, 4.0, 3.5]))
    network.advance(MS)
    receiver.step(MS)
    assert inputs == pytest.approx([0.0, 0.0, 0.0, 12.0, 4.0, 3.5], abs=3e-3)


BASE = {"robot": "tendril",
        "sensor": [{"message": "TendonTensions", "signals": {"T_1": "T_1", "T_2": "T_2", "T_3": "T_3"}}],
        "actuator": [{"message": "MotorCommand", "signals": {"u_cmd_1": "u_cmd_1", "u_cmd_2": "u_cmd_2",
                                                              "u_cmd_3": "u_cmd_3"}}]}


@pytest.mark.parametrize("change,fragment", [
    ({"robot": "octarm"}, "robot = 'octarm'"),
    ({"colour": 1}, "unknown key(s) colour"),
    ({"sensor": [{"message": "NoSuchFrame", "signals": {}}]}, "sensor[0].message = 'NoSuchFrame'"),
    ({"sensor": [{"message": "TendonTensions", "signals": {"T_1": "T_1", "T_2": "T_2", "T_9": "T_3"}}]},
     "sensor[0].signals.T_9"),
    ({"sensor": [{"message": "TendonTensions", "signals": {"T_1": "T_1", "T_2": "T_2"}}]}, "needs a variable for T_3"),
    ({"safe_state": {"timeout_cycles": 0}}, "timeout_cycles = 0"),
    ({"safe_state": {"hold": {"pulse_peak": "T_1"}}}, "safe_state.hold.pulse_peak"),
    ({"safe_state": {"set": {"pulse_peak": 0.0}}}, "safe_state.set.pulse_peak: not a plant input"),
    ({"safe_state": {"set": {"u_cmd_1": "u_1"}}}, "safe_state.set.u_cmd_1 = 'u_1' must be a finite number"),
    ({"safe_state": {"set": {"u_cmd_1": True}}}, "safe_state.set.u_cmd_1 = True must be a finite number"),
    ({"safe_state": {"set": {"u_cmd_1": 0.0}, "hold": {"u_cmd_1": "u_1"}}}, "safe_state.set.u_cmd_1: also in"),
    ({"safe_state": {"hold": {"u_cmd_1": 0.0}}}, "safe_state.hold.u_cmd_1 = 0.0 must name a plant output"),
    ({"safe_state": {"set": [1.0]}}, "safe_state.set must be a table"),
    ({"safe_state": {"brake": {}}}, "safe_state: unknown key(s) brake"),
])
def test_mapping_errors_name_the_key(change, fragment):
    with pytest.raises(MappingError) as error:
        parse_mapping({**BASE, **change}, "tendril", "fixtures/mappings/tendril.toml", "tendril")
    assert fragment in str(error.value) and "fixtures/mappings/tendril.toml" in str(error.value)


def test_unknown_plant_variable_is_named(rig):
    network, plant_bus, _ = rig
    mapping = parse_mapping({**BASE, "sensor": [{"message": "TendonTensions",
                                                 "signals": {"T_1": "T_1", "T_2": "T_2", "T_3": "tension_3"}}]},
                            "tendril", "m.toml", "tendril")
    with pytest.raises(MappingError, match="tension_3"):
        SensorPublisher(plant_bus, mapping, CHANNELS, [0.0] * len(CHANNELS))


def test_out_of_range_command_is_a_clear_error():
    sender = E2ESender(codecs_for("tendril")["MotorCommand"])
    from buscontract.codec import SignalRangeError
    with pytest.raises(SignalRangeError, match="MotorCommand.u_cmd_1"):
        sender.encode([0.5, 0.0, 0.0])
