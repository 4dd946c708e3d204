"""A robot defined only in test data runs end to end through the rig: the Probe (tests/robots/probe/: its FMU built
here from the shared FMI layer, its DBC, mapping, sensor spec and robot description), stepped with pulses, a
sphere and a wall, scored against its own truth, with the generic reference node as its DUT. Nothing in harness/
or buscontract/ knows it."""
from __future__ import annotations

from pathlib import Path

import can
import numpy as np
import pytest

from harness.outputs.sinks import write_outputs
from harness.plan.loader import PlanError, load_plan_data
from harness.runner import RunOptions, execute_plan, run_plan

PROBE = Path(__file__).resolve().parent / "robots" / "probe"
CONTRACT = str(PROBE / "probe.dbc")
DUT = {"node": "harness.reference:ThresholdNode",
       "config": {"contract": CONTRACT, "message": "ProbePosition", "signal": "pos_x", "mode": "deviation",
                  "threshold": 5e-4, "detector": "bump", "refractory": 0.6,
                  "command_message": "ForceCommand", "command": [0.0, 0.0, 0.0]}}
# A 2 N, 20 ms half-sine gives the 0.2 kg mass 25.5 mN s: 0.13 m/s, an excursion of v/omega = 2.8 mm at
# omega = sqrt(400/0.2) = 44.7 rad/s. The sphere's surface sits 2 mm out along +x, so the first pulse (+x) drives the
# mass into it a quarter period later (35 ms: one truth episode with the pulse); the second (-x) into the wall 2 mm
# out along -x. The ringing decays by e in 1/(zeta omega) = 0.2 s, inside the node's 0.6 s refractory time.
PLAN = {
    "plan": {"name": "probe-bumps", "plant": "probe", "duration": 2.0, "seed": 3},
    "operator": {"goal": "hold", "position": [0.0, 0.0, 0.0]},
    "impact": [{"t": 0.5, "duration": 0.02, "peak_force": 2.0, "direction": [1.0, 0.0, 0.0], "where": "mass"},
               {"t": 1.4, "duration": 0.02, "peak_force": 2.0, "direction": [-1.0, 0.0, 0.0]}],
    "obstacle": [{"kind": "sphere", "center": [0.052, 0.0, 0.0], "radius": 0.05, "material": "rubber"},
                 {"kind": "plane", "normal": [1.0, 0.0, 0.0], "offset": -0.002, "stiffness": 3000.0}],
    "dut": DUT,
    "expect": [{"metric": "bump.recall", "op": ">=", "value": 1.0},
               {"metric": "bump.false_alarms", "op": "==", "value": 0.0},
               {"metric": "truth.episodes", "op": "==", "value": 2.0}],
}


@pytest.fixture
def probe_robot(probe_fmu_dir, monkeypatch):
    monkeypatch.setenv("HARNESS_FMU_PATH", str(probe_fmu_dir))
    monkeypatch.setenv("HARNESS_ROBOT_PATH", str(PROBE / "robots"))


def test_the_probe_runs_end_to_end(probe_robot, tmp_path):
    loaded = load_plan_data(PLAN, "probe-bumps.toml")
    assert loaded.robot.sites == ("mass",) and loaded.interface.spheres.count == 1
    result = run_plan(loaded, RunOptions(out_dir=str(tmp_path)))
    assert result.verdict == "pass", result.reason
    folder = write_outputs(result, tmp_path)
    report = (folder / "report.html").read_text()
    assert "Contact and detections" in report and "bump detections" in report   # no diag channel: one figure
    detections = [e for e in result.events if e["detector"] == "bump"]
    assert [e["t_true"] for e in detections] == pytest.approx([0.5, 1.4], abs=2e-3)   # truth onsets: |F| > 0.05 N
    assert all(0 < e["latency"] < 0.03 for e in detections)
    with can.BLFReader(str(folder / "can.blf")) as log:
        ids = {m.arbitration_id for m in log}
    assert {0x020, 0x100, 0x200, 0x301, 0x400, 0x401, 0x430} <= ids   # SYNC, command, sensor, goal, events, beat


def test_the_probe_meets_its_obstacles_through_the_fmu_slots(probe_robot):
    from harness.runner import execute_plan

    loaded = load_plan_data({**PLAN, "expect": []}, "probe-bumps.toml")
    traces = execute_plan(loaded, RunOptions()).traces
    time = traces["time"]
    sphere, wall = traces["truth.sphere_1_force"], traces["truth.obstacle_1_force"]
    assert sphere.max() > 0.1 and wall.max() > 0.1
    assert 0.5 < time[np.argmax(sphere > 0)] < 0.6 and 1.4 < time[np.argmax(wall > 0)] < 1.5
    # the sphere's force is the rubber's Hunt-Crossley law at the penetration the truth reports
    peak = int(np.argmax(sphere))
    position = np.array([traces[f"truth.pos_{a}"][peak] for a in "xyz"])
    depth = 0.05 - np.linalg.norm(position - np.array([0.052, 0.0, 0.0]))
    rate = -(traces["truth.pos_x"][peak + 1] - traces["truth.pos_x"][peak - 1]) / 0.002
    assert sphere[peak] == pytest.approx(7224.0 * depth * (1 + 1.5 * 0.2 * rate), rel=0.02, abs=2e-3)


@pytest.mark.parametrize("change,message", [
    ({"expect": [{"metric": "lw.recall", "op": ">=", "value": 1.0}]}, "no producer computes 'lw.recall'"),
    ({"operator": {"goal": "circumnutation", "bend": 0.5, "period": 2.0}}, "not a goal of the probe"),
    ({"operator": {"goal": "hold", "theta": [0.1, 0.2]}}, "no parameter 'theta'"),
    ({"impact": [{"t": 0.5, "duration": 0.02, "peak_force": 2.0, "direction": [1.0, 0.0, 0.0], "where": "tip"}]},
     "'tip' is not a contact site of the probe"),
    ({"obstacle": [{"kind": "sphere", "center": [0.0, 0.0, 0.1], "radius": 0.05}] * 2}, "the probe FMU has 1"),
])
def test_the_probe_plans_are_checked_against_its_own_data(probe_robot, change, message):
    with pytest.raises(PlanError, match=message):
        load_plan_data({**PLAN, **change}, "bad.toml")


def fd_probe(folder: Path, data_bitrate: int) -> str:
    """The probe with its position frame on CAN FD with bit-rate switch, as a robot of its own (`probe_fd`) whose
    description gives the data bitrate; returns its contract path."""
    text = (PROBE / "probe.dbc").read_text()
    for anchor, addition in (
            ('BA_DEF_ SG_  "GenSigStartValue" FLOAT -1e+100 1e+100;\n',
             'BA_DEF_ BO_  "VFrameFormat" ENUM  "StandardCAN","ExtendedCAN","reserved","J1939PG","reserved",'
             '"reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved",'
             '"StandardCAN_FD","ExtendedCAN_FD";\nBA_DEF_ BO_  "CANFD_BRS" ENUM  "0","1";\n'),
            ('BA_DEF_DEF_  "GenSigStartValue" 0;\n', 'BA_DEF_DEF_  "VFrameFormat" "StandardCAN";\n'
                                                     'BA_DEF_DEF_  "CANFD_BRS" "1";\n'),
            ('BA_ "E2EDataId" BO_ 512 3003;\n', 'BA_ "VFrameFormat" BO_ 512 14;\nBA_ "CANFD_BRS" BO_ 512 1;\n')):
        assert anchor in text
        text = text.replace(anchor, anchor + addition)
    contract = folder / "probe_fd.dbc"
    contract.write_text(text)
    for name in ("mapping", "sensors"):
        (folder / f"{name}.toml").write_text((PROBE / f"{name}.toml").read_text().replace('robot = "probe"',
                                                                                          'robot = "probe_fd"'))
    (folder / "probe_fd.toml").write_text(
        f'name = "probe_fd"\nfmu = "Probe"\ncontract = "{contract}"\nmapping = "mapping.toml"\n'
        f'sensors = "sensors.toml"\nsites = ["mass"]\n\n[bus]\ndata_bitrate = {data_bitrate}\n')
    return str(contract)


def test_a_robot_whose_bus_is_can_fd_is_timed_with_the_bit_rate_switch(probe_fmu_dir, monkeypatch, tmp_path):
    """The same plan on the probe's CAN FD variant at a 2 and a 5 Mbit/s data phase: the position frames go out as
    FD with BRS, and the bus is busier at 2 Mbit/s by exactly their data-phase bits at the two rates."""
    from buscontract.frame_bits import fd_frame_bits
    from harness.runner import execute_plan

    monkeypatch.setenv("HARNESS_FMU_PATH", str(probe_fmu_dir))
    loads, logs = {}, {}
    for rate in (2_000_000, 5_000_000):
        folder = tmp_path / str(rate)
        folder.mkdir()
        monkeypatch.setenv("HARNESS_ROBOT_PATH", str(folder))
        contract = fd_probe(folder, rate)
        plan = {**PLAN, "plan": {**PLAN["plan"], "plant": "probe_fd", "name": f"fd-{rate}"},
                "dut": {**DUT, "config": {**DUT["config"], "contract": contract}}}
        loaded = load_plan_data(plan, "fd.toml")
        assert loaded.robot.bus.data_bitrate == rate
        record = execute_plan(loaded, RunOptions(out_dir=str(folder)))
        assert record.verdict_error is None
        loads[rate] = record.bus["bus.load_mean"]
        with can.BLFReader(str(folder / f"fd-{rate}" / "can.blf")) as log:
            logs[rate] = [m for m in log if m.arbitration_id == 0x200 and m.channel == 1]
    assert logs[2_000_000] and all(m.is_fd and m.bitrate_switch for m in logs[2_000_000])
    assert [bytes(m.data) for m in logs[2_000_000]] == [bytes(m.data) for m in logs[5_000_000]]
    data_bits = sum(fd_frame_bits(0x200, bytes(m.data)).data for m in logs[2_000_000])
    expected = data_bits * (1 / 2e6 - 1 / 5e6) / PLAN["plan"]["duration"]
    assert loads[2_000_000] - loads[5_000_000] == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("spec,fd,data_bitrate", [
    ("hub", True, 5_000_000), ("hub:127.0.0.1:5000/diag", True, 5_000_000), ("hub?fd=1&data_bitrate=2000000", True,
                                                                              2_000_000),
    ("socketcan:can0?bitrate=1000000", True, 5_000_000)])
def test_an_fd_robot_joins_an_external_bus_as_fd(spec, fd, data_bitrate):
    from buscontract.busspec import parse_bus_spec
    from harness.robot import BusSettings
    from harness.runner import external_bus_spec

    parsed = parse_bus_spec(external_bus_spec(spec, BusSettings(1_000_000, 5_000_000)))
    assert parsed.fd is fd and parsed.data_bitrate == data_bitrate
    assert external_bus_spec(spec, BusSettings()) == spec          # a classic robot's spec is left alone


def test_a_description_whose_sites_do_not_match_the_fmu_is_refused(probe_fmu_dir, monkeypatch, tmp_path):
    monkeypatch.setenv("HARNESS_FMU_PATH", str(probe_fmu_dir))
    monkeypatch.setenv("HARNESS_ROBOT_PATH", str(tmp_path))
    text = (PROBE / "robots" / "probe.toml").read_text().replace('sites = ["mass"]', 'sites = ["mass", "handle"]')
    text = text.replace('"../', f'"{PROBE}/')
    (tmp_path / "probe.toml").write_text(text)
    with pytest.raises(PlanError, match=r"sites names 2 contact site\(s\), the Probe.fmu FMU has 1"):
        load_plan_data(PLAN, "two-sites.toml")


def _probe_with_sensors(folder: Path, sensors: str) -> None:
    """The probe's description in `folder`, with this sensor spec in place of its own."""
    (folder / "sensors.toml").write_text(sensors)
    text = (PROBE / "robots" / "probe.toml").read_text().replace('"../', f'"{PROBE}/')
    text = text.replace(f'"{PROBE}/sensors.toml"', f'"{folder}/sensors.toml"')
    (folder / "probe.toml").write_text(text)


def test_a_redundant_sensor_measures_its_source_with_noise_of_its_own(probe_fmu_dir, monkeypatch, tmp_path):
    """A channel with `source` measures that output: a second, redundant encoder on pos_x (a safety-rated robot's
    dual channel) traces the same truth, quantised alike, with its own noise stream."""
    monkeypatch.setenv("HARNESS_FMU_PATH", str(probe_fmu_dir))
    monkeypatch.setenv("HARNESS_ROBOT_PATH", str(tmp_path))
    sensors = (PROBE / "sensors.toml").read_text()
    sensors = sensors.replace("[channel.pos_x]\nunit = \"m\"\nresolution = 2e-5",
                              "[channel.pos_x]\nunit = \"m\"\nresolution = 2e-5\nnoise = 5e-6")
    sensors += '\n[channel.pos_x_second]\nsource = "pos_x"\nunit = "m"\nresolution = 2e-5\nnoise = 5e-6\n'
    _probe_with_sensors(tmp_path, sensors)
    record = execute_plan(load_plan_data(PLAN, "redundant.toml"), RunOptions())
    assert record.verdict_error is None, record.verdict_error
    first, second = record.traces["measured.pos_x"], record.traces["measured.pos_x_second"]
    truth = record.traces["truth.pos_x"]
    for measured in (first, second):
        assert np.max(np.abs(measured - truth)) < 1e-5 + 6 * 5e-6   # half a step and six sigma of noise
    assert np.count_nonzero(first != second) > len(first) // 10    # independent noise: they disagree often


def test_a_sensor_source_that_is_not_an_output_is_refused(probe_fmu_dir, monkeypatch, tmp_path):
    monkeypatch.setenv("HARNESS_FMU_PATH", str(probe_fmu_dir))
    monkeypatch.setenv("HARNESS_ROBOT_PATH", str(tmp_path))
    _probe_with_sensors(tmp_path, (PROBE / "sensors.toml").read_text()
                        + '\n[channel.spare]\nsource = "pos_w"\nunit = "m"\n')
    with pytest.raises(PlanError, match=r"sensors.toml: channel.spare: 'pos_w' is not an output of the Probe FMU"):
        load_plan_data(PLAN, "spare.toml")
    _probe_with_sensors(tmp_path, '[channel.pos_x]\nsource = 3\n')
    with pytest.raises(PlanError, match=r"channel.pos_x: source must be the name of a plant output"):
        load_plan_data(PLAN, "spare.toml")
