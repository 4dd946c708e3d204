"""Every landed plan run both ways — compiled (the lockstep bus of harness/kernel/bus.c, the plant side of
harness/kernel/plant_side_type.c) and in the Python reference (`RunOptions.reference_path`) — gives the same can.blf
bytes, the same traces and the same result.json outside `timing`; and each run's `timing.path` says which ran. So
does the reference plan with sender faults of every kind and sensor faults (the compiled bus hands the faulted
frames to the faults in Python; dropouts go to the publisher's reference encoder)."""
from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from harness.cli import main

PLAN_DIR = Path(__file__).resolve().parents[1] / "test_plans"
PLANS = sorted(PLAN_DIR.glob("tendril/*.toml")) + sorted(PLAN_DIR.glob("arm/*.toml"))   # the OctArm's take minutes


COMPILED_PARTS = ("lockstep_bus", "sensor_chain", "sensor_publisher_sync", "traces")


def _outputs(plan: Path, folder: Path, reference: bool) -> tuple[bytes, dict, dict]:
    arguments = ["run", str(plan), "--out", str(folder), "--no-progress"] + (["--reference-path"] if reference else [])
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(arguments) in (0, 1)
    (run_dir,) = [p for p in folder.iterdir() if p.is_dir()]
    record = json.loads((run_dir / "result.json").read_text().replace(str(folder), "<out>"))
    path = record.pop("timing")["path"]
    assert path["lockstep_bus"] == ("python: the run asked for the Python reference path" if reference else
                                    "compiled"), path
    for part in COMPILED_PARTS[1:]:
        assert path[part].startswith("python: the lockstep bus runs in Python") if reference else \
            path[part] == "compiled", (part, path)
    table = pq.read_table(run_dir / "traces.parquet").to_pydict()
    return (run_dir / "can.blf").read_bytes(), table, record


def _both_ways(plan: Path, folder: Path) -> tuple[bytes, dict, dict]:
    """The plan run compiled and in the reference: the same can.blf bytes, traces and result.json outside timing
    (the compiled run's outputs returned)."""
    compiled = _outputs(plan, folder / "compiled", reference=False)
    reference = _outputs(plan, folder / "reference", reference=True)
    assert compiled[0] == reference[0], "can.blf differs"
    assert compiled[1].keys() == reference[1].keys()
    for name in compiled[1]:
        np.testing.assert_array_equal(np.asarray(compiled[1][name], dtype=float),
                                      np.asarray(reference[1][name], dtype=float), err_msg=name)
    assert compiled[2] == reference[2]
    return compiled


REFERENCE = PLANS[[p.stem for p in PLANS].index("static-taps-reference")]
FAULTS = """
[[fault]]
message = "TendonLengths"
kind = "drop"
probability = 0.05
burst = 2
start = 0.5

[[fault]]
message = "MotorCommand"
kind = "delay"
delay = 0.0004
jitter = 0.0003

[[fault]]
node = "dut"
kind = "corrupt"
probability = 0.02
start = 1.0
end = 2.5

[[fault]]
message = "TendonTensions"
kind = "reorder"
probability = 0.03

[[fault]]
message = "TendonTensions"
kind = "frozen"
start = 3.0
end = 3.2

[[fault]]
message = "MotorCommand"
kind = "silence"
start = 3.5
end = 3.52

[[fault]]
signal = "dL_2"
kind = "dropout"
probability = 0.1
start = 0.2

[[fault]]
signal = "T_1"
kind = "drift"
random_walk = 0.05
"""


def test_both_paths_give_the_same_run_with_sender_and_sensor_faults(tmp_path):
    plan = tmp_path / "faulted.toml"
    plan.write_text(REFERENCE.read_text().replace('name = "tendril-static-taps-reference"', 'name = "faulted"')
                    .replace("[dut]", FAULTS + "\n[dut]", 1))
    compiled = _both_ways(plan, tmp_path)
    measured = {m["name"]: m["value"] for m in compiled[2]["measurements"]}
    assert measured["bus.frames_lost"] > 0 and measured["bus.rejected_commands"] > 0, "the faults never acted"
    assert measured["safety.command_timeouts"] == 1
    assert np.isnan(np.asarray(compiled[1]["measured.dL_2"], dtype=float)).any(), "no dropout"


@pytest.mark.parametrize("plan", PLANS, ids=[f"{p.parent.name}/{p.stem}" for p in PLANS])
def test_both_paths_give_the_same_run(plan, tmp_path):
    _both_ways(plan, tmp_path)
