"""`harness sweep`: a recorded run's CAN log replayed through the preset's offline path scores every threshold as a
rerun at that threshold scores it (checked by rerunning: a held robot does not react to its detections, so the
rerun sees the same measurements), on the Tendril (vectorised twins) and the OctArm (its online estimator and
detectors replayed, told the node's commands), with lost and corrupted frames; bad input is one line and exit 2."""
from __future__ import annotations

import json
import contextlib
import io
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from harness.cli import main as harness_main
from harness.outputs.sinks import write_outputs
from harness.plan.loader import load_plan_data
from harness.runner import RunOptions, run_plan
from harness.sweep import SweepError, load_run, sweep_run, thresholds_for

ROOT = Path(__file__).resolve().parents[1]
TAPS = [{"t": 2.0, "duration": 0.02, "peak_force": 0.5, "direction": [1.0, 0.0, 0.0]},
        {"t": 4.5, "duration": 0.02, "peak_force": 0.3, "direction": [0.0, -1.0, 0.0]},
        {"t": 6.5, "duration": 0.02, "peak_force": 0.8, "direction": [0.6, 0.8, 0.0]}]
HELD = {
    "tendril": {
        "plan": {"name": "sweep-tendril", "plant": "tendril", "duration": 8.0, "seed": 3},
        "operator": {"goal": "hold", "theta": [0.0, 0.0]},
        "impact": TAPS,
        "fault": [{"message": "TendonLengths", "kind": "drop", "probability": 0.002},
                  {"message": "TendonTensions", "kind": "corrupt", "probability": 0.002, "bits": 2}],
        "dut": {"node": "contact.continuum:ContinuumNode", "preset": "tuned-static"},
    },
    "octarm": {
        "plan": {"name": "sweep-octarm", "plant": "octarm", "duration": 8.0, "seed": 4},
        "plant": {"inputs": {f"p_cmd_{i}": 3e5 for i in range(1, 10)}},
        "operator": {"goal": "hold", "theta": [0.0] * 6},
        "impact": [{**tap, "peak_force": 20 * tap["peak_force"]} for tap in TAPS],
        "fault": [{"message": "MusclePressures", "kind": "drop", "probability": 0.002}],
        "dut": {"node": "contact.continuum:ContinuumNode", "preset": "tuned-static", "config": {"robot": "octarm"}},
    },
}
FACTORS = (0.5, 2.0)


def _run(data: dict, out_dir, thresholds: dict[str, float] | None = None):
    if thresholds is not None:
        data = {**data, "dut": {**data["dut"], "config": {**data["dut"].get("config", {}), "thresholds": thresholds}}}
    result = run_plan(load_plan_data(data, "inline.toml", json.dumps(data)), RunOptions(out_dir=str(out_dir)))
    write_outputs(result, out_dir)
    return result


@pytest.mark.parametrize("robot", sorted(HELD))
def test_a_sweep_scores_each_threshold_as_a_rerun_at_it(robot, tmp_path):
    data = HELD[robot]
    result = _run(data, tmp_path / "run")
    run = load_run(tmp_path / "run" / data["plan"]["name"])
    points = sweep_run(run, spec="x" + ",".join(str(f) for f in FACTORS))
    operating = {p.detector: p.threshold for p in points if p.operating}
    assert len(points) == len(operating) * (len(FACTORS) + 1)
    fired = 0
    for factor in (1.0, *FACTORS):
        rerun = result if factor == 1.0 else _run(data, tmp_path / f"x{factor}",
                                                  {d: t * factor for d, t in operating.items()})
        measured = {m.name: m.value for m in rerun.measurements}
        for point in points:
            if not math.isclose(point.threshold, operating[point.detector] * factor, rel_tol=1e-12):
                continue
            fired += point.true_positives + point.false_alarms
            label = f"{point.detector} at x{factor}"
            assert point.false_alarms == measured[f"{point.detector}.false_alarms"], label
            assert _same(point.recall, measured[f"{point.detector}.recall"]), label
            assert _same(point.latency_median, measured[f"{point.detector}.latency_median"]), label
    assert fired > 10     # the sweep is not judged on silence alone
    if robot == "octarm":     # the LP, which compares pressures with the node's commands, fires below its threshold
        assert any(p.detector == "lp" and p.true_positives + p.false_alarms > 0 for p in points)


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=0, abs_tol=1e-9)


@pytest.mark.parametrize("spec, operating, expected", [
    ("0.1,0.3", 0.2, [0.1, 0.2, 0.3]),
    ("1:100:3", 5.0, [1.0, 5.0, 10.0, 100.0]),
    ("x0.5:2:3", 4.0, [2.0, 4.0, 8.0]),
    ("x2", 3.0, [3.0, 6.0]),
])
def test_threshold_specs(spec, operating, expected):
    assert thresholds_for(spec, operating) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("spec", ["", "a,b", "0:1:3", "2:1:3", "1:2:1", "-1,2", "x1:2", "nan"])
def test_bad_threshold_specs_are_named(spec):
    with pytest.raises(SweepError, match="--thresholds"):
        thresholds_for(spec, 1.0)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("recorded")
    data = {**HELD["tendril"], "plan": {**HELD["tendril"]["plan"], "duration": 3.0}, "impact": TAPS[:1]}
    _run(data, folder)
    return folder / data["plan"]["name"]


@dataclass
class Done:
    returncode: int
    stdout: str
    stderr: str


def _cli(*args) -> Done:
    """`harness sweep ARGS` in this process (the command line's own main; its output captured)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = harness_main(["sweep", *map(str, args)])
    return Done(code, out.getvalue(), err.getvalue())


def test_the_cli_prints_the_points_and_writes_them(recorded, tmp_path):
    out = tmp_path / "points.parquet"
    done = _cli(recorded, "--detector", "mo", "--thresholds", "0.005,0.01", "--out", out)
    assert done.returncode == 0, done.stderr
    assert "<- the run" in done.stdout and done.stdout.count("\nmo ") == 3
    table = pq.read_table(out).to_pylist()
    assert [row["threshold"] for row in table] == [0.005, 0.0075, 0.01]
    assert {row["detector"] for row in table} == {"mo"}


@pytest.mark.parametrize("args, message", [
    (["--detector", "nope"], "--detector nope: the run's DUT runs lw, lvn, lvn_raw, dim, mo"),
    (["--thresholds", "0.1,0.2"], "values in one unit for several detectors"),
    (["--thresholds", "zero"], "--thresholds 'zero'"),
])
def test_bad_options_are_one_line_and_exit_2(recorded, args, message):
    done = _cli(recorded, *args)
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_a_folder_that_is_not_a_run_or_a_run_without_an_offline_path(tmp_path):
    done = _cli(tmp_path)
    assert done.returncode == 2 and "result.json: cannot read the run's result" in done.stderr
    from harness.plan.loader import load_plan

    reference = run_plan(load_plan(ROOT / "test_plans/tendril/static-taps-reference.toml"),
                         RunOptions(out_dir=str(tmp_path)))
    write_outputs(reference, tmp_path)
    done = _cli(tmp_path / reference.plan)
    assert done.returncode == 2 and "names no offline path" in done.stderr, done.stderr


HELD_PLAN = """[plan]
name = "sweep-campaign"
plant = "tendril"
duration = 5.0
seed = 1

[operator]
goal = "hold"
theta = [0.0, 0.0]

[[impact]]
t = 1.5
duration = 0.02
peak_force = 0.5
direction = [1.0, 0.0, 0.0]

[[impact]]
t = 3.5
duration = 0.02
peak_force = 0.7
direction = [0.0, 1.0, 0.0]

[dut]
node = "contact.continuum:ContinuumNode"
preset = "tuned-static"
"""


def _campaign(folder: Path, sweep: str) -> Path:
    (folder / "plan.toml").write_text(HELD_PLAN)
    path = folder / "campaign.toml"
    path.write_text(f"""[campaign]
name = "swept"
plans = ["plan.toml"]
store = "{folder / 'store'}"

[[axis]]
path = "plan.seed"
values = [1, 2]
{sweep}""")
    return path


def test_a_campaign_sweeps_every_run_and_stores_the_points_once(tmp_path, capsys):
    from harness.cli import main as harness_main

    plain = _campaign(tmp_path, "")
    assert harness_main(["campaign", str(plain), "--no-progress"]) == 0
    swept = _campaign(tmp_path, '\n[sweep]\ndetectors = ["dim", "mo"]\nthresholds = "x0.5,2"\n')
    assert harness_main(["campaign", str(swept), "--no-progress"]) == 0
    assert "2 ran now" in capsys.readouterr().out         # the stored runs had no sweep: they ran again
    runs = {row["key"]: row for row in pq.read_table(tmp_path / "store" / "runs.parquet").to_pylist()}
    points = pq.read_table(tmp_path / "store" / "sweeps.parquet").to_pylist()
    assert len(points) == 2 * 2 * 3 and all(row["reason"] == "" for row in points)
    for point in points:
        run = runs[point["run"]]
        assert point["seed"] == run["seed"] and point["axis.plan.seed"] == run["axis.plan.seed"]
        if point["operating"]:
            assert point["recall"] == run[f"m.{point['detector']}.recall"]
            assert point["false_alarms"] == run[f"m.{point['detector']}.false_alarms"]
    assert any(p["false_alarms"] > 0 for p in points if p["detector"] == "dim" and not p["operating"])
    assert harness_main(["campaign", str(swept), "--no-progress"]) == 0
    assert "0 ran now" in capsys.readouterr().out
    assert not list((tmp_path / "store").glob("runs/*"))    # the logs were scratch: nothing kept without --outputs


def test_a_run_folder_with_broken_files_is_one_line(recorded, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(recorded, broken)
    (broken / "traces.parquet").write_bytes(b"not parquet")
    done = _cli(broken)
    assert done.returncode == 2 and "traces.parquet: cannot read the run's traces" in done.stderr, done.stderr
    (broken / "result.json").write_text("[1]")
    done = _cli(broken)
    assert done.returncode == 2 and "not a run's result" in done.stderr
