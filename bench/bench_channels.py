"""µs per step of synthetic robots with many sensor channels against the Tendril's 9, on the same rig (issue 11's
figure, so the arm's 60-taxel skin is priced before it exists). A synthetic robot is data made here, as any robot
is: the Tendril's FMU (its outputs as the measured channels), a copy of its DBC with CAN FD sensor messages of 15
sixteen-bit signals each (counter and CRC-8, 1 ms), a mapping and a sensor spec. The Tendril FMU has 52 outputs;
past them a channel is a redundant sensor of an output (`source`), with its own noise, so 26, 52 and 60 channels
are all measured. Every robot runs the same 10 s hold plan without a DUT, so the figure is the plant side's:
sensor chain, publisher, bus, log, traces. Prints figures; asserts nothing."""
from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path

from harness import fmus
from harness.plan.loader import load_plan
from harness.plant import Plant, find_fmu
from harness.runner import Run, RunOptions

ROOT = Path(__file__).resolve().parents[1]
PER_MESSAGE, FIRST_ID, PRICED = 15, 0x220, 60
DURATION = 10.0
PLAN = """[plan]
name = "{robot}-plant-side"
plant = "{robot}"
duration = {duration}
seed = 1

[operator]
goal = "hold"
theta = [0.0, 0.0]

[dut]
node = "none"
"""


def fmu_outputs() -> list[str]:
    """The Tendril FMU's outputs: the synthetic robots' measured channels are the first n of them (then redundant
    sensors of them)."""
    with Plant(find_fmu("Tendril")) as plant:
        return plant.names("output")


def channels_of(outputs: list[str], n: int) -> list[tuple[str, str]]:
    """n (channel, output measured) pairs: the outputs in order, then redundant sensors of them from the first."""
    return [(outputs[k], outputs[k]) if k < len(outputs) else (f"{outputs[k % len(outputs)]}_{k // len(outputs)}",
                                                                outputs[k % len(outputs)]) for k in range(n)]


def _messages(outputs: list[str]) -> tuple[str, str, list[str]]:
    """DBC message blocks, their attribute lines and the mapping's sensor tables for the channels."""
    blocks, attributes, mapping = [], [], []
    for k in range(0, len(outputs), PER_MESSAGE):
        frame_id, name = FIRST_ID + k // PER_MESSAGE, f"Skin{k // PER_MESSAGE}"
        names = outputs[k:k + PER_MESSAGE]
        lines = [f"BO_ {frame_id} {name}: 32 Plant"]
        lines += [f' SG_ S{k + i} : {16 * i}|16@1- (0.0001,0) [-3|3] "" Dut' for i in range(len(names))]
        lines += [f' SG_ {name}Counter : 240|4@1+ (1,0) [0|15] "" Dut', f' SG_ {name}Crc : 248|8@1+ (1,0) [0|255] "" Dut']
        blocks.append("\n".join(lines) + "\n")
        attributes += [f'BA_ "GenMsgCycleTime" BO_ {frame_id} 1;', f'BA_ "GenMsgSendType" BO_ {frame_id} 0;',
                       f'BA_ "E2EDataId" BO_ {frame_id} {4000 + k};', f'BA_ "VFrameFormat" BO_ {frame_id} 14;',
                       f'BA_ "CANFD_BRS" BO_ {frame_id} 1;', f'BA_ "E2ERole" SG_ {frame_id} {name}Counter 1;',
                       f'BA_ "E2ERole" SG_ {frame_id} {name}Crc 2;']
        signals = ", ".join(f'S{k + i} = "{output}"' for i, output in enumerate(names))
        mapping.append(f'[[sensor]]\nmessage = "{name}"\nsignals = {{ {signals} }}\n')
    return "\n".join(blocks), "\n".join(attributes), mapping


def synthetic_robot(folder: Path, name: str, channels: list[tuple[str, str]]) -> None:
    """robots/<name>.toml and what it names, in `folder`, for these (channel, output measured) pairs."""
    blocks, attributes, sensors = _messages([channel for channel, _ in channels])
    dbc = (ROOT / "buscontract" / "dbc" / "tendril.dbc").read_text()
    definitions = ('BA_DEF_ BO_  "VFrameFormat" ENUM  "StandardCAN","ExtendedCAN","reserved","J1939PG",'
                   + ",".join(['"reserved"'] * 10) + ',"StandardCAN_FD","ExtendedCAN_FD";\n'
                   'BA_DEF_ BO_  "CANFD_BRS" ENUM  "0","1";\n')
    dbc = dbc.replace("BA_DEF_DEF_ ", definitions + "BA_DEF_DEF_ ", 1)
    dbc = dbc.replace("\nCM_ ", "\n" + blocks + "\nCM_ ", 1) + "\n" + attributes + "\n"
    (folder / f"{name}.dbc").write_text(dbc)
    tendril_mapping = (ROOT / "fixtures" / "mappings" / "tendril.toml").read_text()
    actuators = tendril_mapping[tendril_mapping.index("\n[[actuator]]") + 1:]
    (folder / f"{name}-mapping.toml").write_text(f'robot = "{name}"\n\n' + "\n".join(sensors) + "\n" + actuators)
    spec = [f'robot = "{name}"\n'] + [f'[channel.{c}]\nsource = "{o}"\nresolution = 1e-4\nnoise = 1e-4\n'
                                       f'range = [-3.0, 3.0]\n' for c, o in channels]
    (folder / f"{name}-sensors.toml").write_text("\n".join(spec))
    (folder / "robots").mkdir(exist_ok=True)
    (folder / "robots" / f"{name}.toml").write_text(
        f'name = "{name}"\nfmu = "Tendril"\ncontract = "../{name}.dbc"\nmapping = "../{name}-mapping.toml"\n'
        f'sensors = "../{name}-sensors.toml"\nsites = ["tip"]\ndut = "none"\n\n[bus]\nbitrate = 1_000_000\n'
        'data_bitrate = 5_000_000\n')


def step_us(robot: str, folder: Path) -> tuple[float, float]:
    """(µs per step of the loop, µs per step of the whole run with its build and its outputs), best of 2."""
    plan = folder / f"{robot}.toml"
    plan.write_text(PLAN.format(robot=robot, duration=DURATION))
    loop = whole = math.inf
    for _ in range(2):
        run = Run(load_plan(plan), RunOptions(out_dir=str(folder / "out")))
        started = time.perf_counter()
        record = run.execute()
        elapsed = time.perf_counter() - started
        assert record.verdict_error is None, record.verdict_error
        assert record.timing["path"]["sensor_chain"] == "compiled", record.timing["path"]
        loop = min(loop, record.timing["step_mean"] * 1e6)
        whole = min(whole, elapsed / record.step_count * 1e6)
    return loop, whole


def main() -> None:
    fmus.ensure_built()
    outputs = fmu_outputs()
    counts = (len(outputs) // 2, len(outputs), PRICED)
    with tempfile.TemporaryDirectory() as directory:
        folder = Path(directory)
        for n in counts:
            synthetic_robot(folder, f"synth{n}", channels_of(outputs, n))
        os.environ["HARNESS_ROBOT_PATH"] = str(folder / "robots")
        tendril, tendril_whole = step_us("tendril", folder)
        measured = {n: step_us(f"synth{n}", folder) for n in counts}
    slope = (measured[counts[1]][0] - measured[counts[0]][0]) / (counts[1] - counts[0])
    print(f"plant side per 1 ms step, {DURATION:g} s hold plan, no DUT (sensor chain, publisher, bus, log, traces), "
          f"best of 2; the loop's mean step, and the whole run per step (build, parquet and log files included):")
    print(f"  Tendril, 9 channels in 3 classic frames        {tendril:7.1f} us              (whole run "
          f"{tendril_whole:5.1f} us)")
    for n, (us, whole) in measured.items():
        print(f"  synthetic, {n:2d} channels in {-(-n // PER_MESSAGE)} CAN FD frames     {us:7.1f} us = "
              f"{us / tendril:.2f}x the Tendril (whole run {whole:5.1f} us = {whole / tendril_whole:.2f}x)"
              + ("   (issue 11's target: <= 2x)" if n == PRICED else ""))
    print(f"  {slope:.2f} us per channel between {counts[0]} and {counts[1]} channels")


if __name__ == "__main__":
    main()
