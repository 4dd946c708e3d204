"""Campaigns (harness/campaign/, issue 15): the campaign file's one-line errors, the designs' points (the grid's
product, the Latin hypercube's one point per stratum), plan values set by path, the store's atomic and resumable
rows, and a small campaign through a local Dask cluster and through a scheduler and a worker started as processes
of their own."""
from __future__ import annotations

import math
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness.campaign.designs import points
from harness.campaign.resolve import CampaignError, load_campaign
from harness.campaign.schema import Campaign
from harness.campaign.store import ResultStore
from harness.cli import main as harness_main

ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "test_plans" / "tendril" / "static-taps-reference.toml"
HARNESS = [sys.executable, "-m", "harness.cli"]


def write(folder: Path, text: str, name: str = "campaign.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def tiny(folder: Path, axes: str = "", extra: str = "") -> Path:
    """A campaign of the Tendril's reference plan (4 s, its taps at 1, 2 and 3 s), its store in `folder`."""
    plan = PLAN.read_text()
    (folder / "plan.toml").write_text(plan)
    return write(folder, f"""[campaign]
name = "tiny"
plans = ["plan.toml"]
store = "{folder / 'store'}"
{extra}
{axes}""")


SEEDS = """[[axis]]
path = "plan.seed"
values = [1, 2]
"""


@pytest.mark.parametrize("text, message", [
    ("[campaign]\nname = 'x'\n", "campaign.plans: required key is missing"),
    ("[campaign]\nname = 'x'\nplans = ['nothing-*.toml']\n", "names no plan file"),
    ("[campaign]\nname = 'x'\nplans = ['p.toml']\ncolour = 1\n", "campaign.colour: unknown key"),
    ("[campaign]\nname = 'x'\nplans = ['p.toml']\ndesign = 'lhs'\n[[axis]]\npath = 'plan.seed'\nlow = 1\nhigh = 9\n",
     "design lhs needs campaign.samples"),
    ("[campaign]\nname = 'x'\nplans = ['p.toml']\ndesign = 'sobol'\n[[axis]]\npath = 'plan.seed'\nvalues = [1]\n",
     "design 'sobol' is not one of"),
    ("[campaign]\nname = 'x'\nplans = ['p.toml']\n[[axis]]\npath = 'plan.seed'\nvalues = [1]\nlow = 0\nhigh = 1\n",
     "give values, or low and high"),
    ("[campaign]\nname = 'x'\nplans = ['p.toml']\n[[axis]]\npath = 'fault[3].rate'\nvalues = [1.0]\n",
     "the plan has no list 'fault'"),
    ("[campaign]\nname = 'x'\nplans = ['p.toml']\n[[axis]]\npath = 'plan.seed'\nvalues = [-1]\n",
     "plan.seed: Input should be greater than or equal to 0"),
    ("[campaign]\nname = 'x'\nplans = ['p.toml']\n[[axis]]\npath = 'plan.seed'\nvalues = [1]\n"
     "[[axis]]\npath = 'plan.seed'\nvalues = [2]\n", "axis plan.seed is given twice"),
    ("[campaign\n", "not a TOML file"),
    ("[campaign]\nname = 'x'\nplans = ['p.toml']\n[sweep]\nthresholds = 'abc'\n", "sweep.thresholds: not a list"),
    ("[campaign]\nname = 'x'\nplans = ['p.toml']\n[sweep]\nthresholds = '0.1,0.2'\n",
     "values in one unit for several detectors"),
    ("[campaign]\nname = 'x'\nplans = ['p.toml']\n[[expect]]\nsearch = 'mo'\nlow = 1\n", "not one of the searches"),
])
def test_a_bad_campaign_file_is_one_line_and_exit_2(tmp_path, capsys, text, message, built_fmus):
    shutil.copy(PLAN, tmp_path / "p.toml")
    path = write(tmp_path, text)
    assert harness_main(["campaign", str(path)]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and error.startswith(str(path)) and message in error


def test_the_grid_is_every_combination_and_a_log_range_spreads_evenly():
    model = Campaign.model_validate({"campaign": {"name": "g", "plans": ["p"]}, "axis": [
        {"path": "a", "values": [1, 2, 3]},
        {"path": "b.c", "low": 1e-6, "high": 1e-3, "scale": "log", "count": 4}]})
    grid = points(model.axis, model.campaign)
    assert len(grid) == 12
    assert sorted({p["b.c"] for p in grid}) == pytest.approx([1e-6, 1e-5, 1e-4, 1e-3], rel=1e-12)
    assert {(p["a"], round(math.log10(p["b.c"]))) for p in grid} == {(a, e) for a in (1, 2, 3) for e in (-6, -5, -4, -3)}


def test_a_latin_hypercube_puts_one_point_in_each_stratum_of_every_axis_and_is_seeded():
    samples = 20
    spec = {"campaign": {"name": "l", "plans": ["p"], "design": "lhs", "samples": samples, "seed": 7}, "axis": [
        {"path": "x", "low": 0.0, "high": 10.0},
        {"path": "y", "low": 1.0, "high": 1e4, "scale": "log"},
        {"path": "n", "low": 0.0, "high": 19.0, "integer": True}]}
    model = Campaign.model_validate(spec)
    design = points(model.axis, model.campaign)
    assert len(design) == samples
    strata_x = sorted(int(p["x"] / 10.0 * samples) for p in design)
    strata_y = sorted(int(math.log10(p["y"]) / 4.0 * samples) for p in design)
    assert strata_x == list(range(samples)) and strata_y == list(range(samples))
    assert all(isinstance(p["n"], int) for p in design)
    assert design == points(model.axis, model.campaign)                           # the seed fixes it
    other = Campaign.model_validate({**spec, "campaign": {**spec["campaign"], "seed": 8}})
    assert design != points(other.axis, other.campaign)


def test_axis_values_land_in_the_plan_by_path_and_make_their_tables(tmp_path, built_fmus):
    path = tiny(tmp_path, """[[axis]]
path = "plant.params.friction_mu"
values = [0.1, 0.3]

[[axis]]
path = "dut.config.threshold"
values = [6e-5]
""")
    campaign = load_campaign(path)
    assert len(campaign.runs) == 2 and len({run.key for run in campaign.runs}) == 2
    first = campaign.runs[0].data
    assert first["plant"]["params"]["friction_mu"] == 0.1 and first["dut"]["config"]["threshold"] == 6e-5
    assert load_campaign(path).runs[0].key == campaign.runs[0].key                  # the key is a pure hash


def test_the_store_is_read_by_pandas_replaces_a_key_and_survives_a_half_written_file(tmp_path):
    import pandas as pd

    store = ResultStore(tmp_path)
    store.add({"key": "a", "verdict": "pass", "m.x": 1.0})
    store.add({"key": "b", "verdict": "fail", "m.y": 2.0})
    store.add({"key": "a", "verdict": "error", "reason": "again"})
    frame = pd.read_parquet(store.path)
    assert sorted(frame["key"]) == ["a", "b"] and frame.set_index("key").loc["a", "verdict"] == "error"
    # a kill during a write leaves its partial file beside the store, never in it
    (tmp_path / ".runs.parquet.999.partial").write_bytes(b"PAR1 half a file")
    assert ResultStore(tmp_path).keys == {"a", "b"}
    store.path.write_bytes(b"not parquet")
    with pytest.raises(ValueError, match="not a readable result store"):
        ResultStore(tmp_path)


def test_a_campaign_runs_on_a_local_cluster_and_a_second_call_does_nothing_new(tmp_path, capsys, built_fmus):
    path = tiny(tmp_path, SEEDS)
    assert harness_main(["campaign", str(path), "--workers", "2", "--no-progress"]) == 0
    assert "2 runs, 0 stored before, 2 ran now (0 ended in error)" in capsys.readouterr().out
    import pandas as pd

    frame = pd.read_parquet(tmp_path / "store" / "runs.parquet")
    assert sorted(frame["axis.plan.seed"]) == [1, 2] and set(frame["verdict"]) <= {"pass", "fail"}
    assert frame["m.lvn_raw.recall"].notna().all() and (frame["wall_time"] > 0).all()
    assert harness_main(["campaign", str(path), "--no-progress"]) == 0
    assert "2 stored before, 0 ran now" in capsys.readouterr().out


def test_a_run_that_ends_in_error_is_a_row_with_its_reason(tmp_path, capsys, built_fmus):
    """Seed 1 is a valid plan, the other end of the range too; a value in between the plan refuses is a row."""
    path = tiny(tmp_path, """[[axis]]
path = "plan.window"
values = [0.1, -1.0, 0.2]
""")
    assert harness_main(["campaign", str(path), "--no-progress"]) == 1      # the campaign judges its run errors
    assert "unmet: campaign.run_errors = 1 (required == 0)" in capsys.readouterr().out
    junit = (tmp_path / "store" / "junit.xml").read_text()
    assert 'failures="1"' in junit and "campaign.run_errors" in junit
    import pandas as pd

    frame = pd.read_parquet(tmp_path / "store" / "runs.parquet").set_index("axis.plan.window")
    assert frame.loc[-1.0, "verdict"] == "error" and "plan.window" in frame.loc[-1.0, "reason"]
    assert frame.loc[0.1, "verdict"] != "error" and frame.loc[0.2, "verdict"] != "error"


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_a_campaign_runs_on_a_scheduler_and_worker_of_their_own(tmp_path, capsys, built_fmus):
    """`dask scheduler` and `dask worker` as separate processes on 127.0.0.1; the campaign only names the address."""
    dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
    if dask is None:
        pytest.skip("the `dask` command is not installed (pip install distributed)")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    environment = {**os.environ, "PYTHONPATH": str(ROOT)}
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard"], env=environment, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    worker = None
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                time.sleep(0.1)
        else:
            pytest.fail("the scheduler did not listen within 60 s")
        worker = subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
                                  env=environment, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        path = tiny(tmp_path, SEEDS)
        assert harness_main(["campaign", str(path), "--scheduler", address, "--no-progress"]) == 0
        assert "2 ran now (0 ended in error)" in capsys.readouterr().out
    finally:
        for process in (worker, scheduler):
            if process is not None:
                process.terminate()
                process.wait(timeout=30)


def test_setting_a_path_makes_missing_tables_but_never_list_elements():
    from harness.campaign.resolve import _set

    data = {"plan": {"seed": 1}, "fault": [{"rate": 1.0}]}
    _set(data, "plant.params.K_b", 0.5, "here")
    _set(data, "fault[0].rate", 2.0, "here")
    assert data["plant"] == {"params": {"K_b": 0.5}} and data["fault"][0]["rate"] == 2.0
    with pytest.raises(CampaignError, match=r"no element \[1\]"):
        _set(data, "fault[1].rate", 2.0, "here")
    with pytest.raises(CampaignError, match="not a table"):
        _set(data, "plan.seed.low", 2.0, "here")


def test_a_signal_stops_the_campaign_with_its_finished_runs_stored_and_the_next_call_finishes(tmp_path, built_fmus):
    import pandas as pd
    import signal

    path = tiny(tmp_path, """[[axis]]
path = "plan.seed"
values = [1, 2, 3, 4, 5, 6]
""")
    store = tmp_path / "store" / "runs.parquet"
    process = subprocess.Popen([*HARNESS, "campaign", str(path), "--no-progress"], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120.0
    while not store.exists() and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    out, err = process.communicate(timeout=120)
    if process.returncode == 0:
        pytest.skip("the campaign finished before the signal reached it")
    assert process.returncode == 3 and "run it again to finish" in err
    stored = len(pd.read_parquet(store))
    assert 1 <= stored < 6
    assert harness_main(["campaign", str(path), "--no-progress"]) == 0
    frame = pd.read_parquet(store)
    assert sorted(frame["axis.plan.seed"]) == [1, 2, 3, 4, 5, 6] and frame["key"].is_unique


SEARCH = """[[axis]]
path = "dut.config.threshold"
low = 1e-5
high = 1e-3
scale = "log"

[search]
axis = "dut.config.threshold"
expect = "lvn_raw.recall"
tolerance = 0.1
"""


def test_a_breakpoint_search_brackets_the_flip_a_grid_finds_and_replays_from_the_store(tmp_path, capsys, built_fmus):
    import pandas as pd

    path = tiny(tmp_path, SEARCH, extra='design = "search"')
    assert harness_main(["campaign", str(path), "--workers", "2", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "breakpoint" in out and "flipped" in out
    (row,) = pd.read_parquet(tmp_path / "store" / "breakpoints.parquet").to_dict("records")
    assert row["low_passes"] and not row["high_passes"] and row["high"] / row["low"] <= 1.1
    assert row["low"] < row["breakpoint"] < row["high"]
    # an independent look: a grid over the range, the flip between the grid points around the breakpoint
    grid = tmp_path / "grid"
    grid.mkdir()
    grid_path = tiny(grid, """[[axis]]
path = "dut.config.threshold"
low = 1e-5
high = 1e-3
scale = "log"
count = 9
""")
    assert harness_main(["campaign", str(grid_path), "--workers", "2", "--no-progress"]) == 0
    scan = pd.read_parquet(grid / "store" / "runs.parquet").sort_values("axis.dut.config.threshold")
    passes = list(zip(scan["axis.dut.config.threshold"], scan["pass.lvn_raw.recall"]))
    assert [p for _, p in passes] == sorted((p for _, p in passes), reverse=True)      # one flip, pass to fail
    last_pass = max(t for t, p in passes if p)
    first_fail = min(t for t, p in passes if not p)
    assert last_pass <= row["breakpoint"] <= first_fail
    capsys.readouterr()
    assert harness_main(["campaign", str(path), "--no-progress"]) == 0
    assert "0 ran now" in capsys.readouterr().out


@pytest.mark.parametrize("text, message", [
    ('design = "search"', "design = 'search' and a [search] table go together"),
    ('design = "grid"\n[search]\naxis = "plan.seed"\nexpect = "x"\ntolerance = 1', "go together"),
    ('design = "search"\n[[axis]]\npath = "plan.seed"\nvalues = [1]\n[search]\naxis = "plan.seed"\nexpect = "x"\n'
     'tolerance = 1', "must be one of the [[axis]] paths, with a range"),
])
def test_a_search_needs_its_table_and_a_range_axis(tmp_path, capsys, text, message, built_fmus):
    shutil.copy(PLAN, tmp_path / "p.toml")
    path = write(tmp_path, f"[campaign]\nname = 'x'\nplans = ['p.toml']\n{text}\n")
    assert harness_main(["campaign", str(path)]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and message in error


def test_a_column_of_mixed_kinds_is_stored_as_text_and_two_writers_merge(tmp_path):
    import pandas as pd

    first, second = ResultStore(tmp_path), ResultStore(tmp_path)
    first.add({"key": "a", "axis.plan.seed": 1})
    second.add({"key": "b", "axis.plan.seed": "abc"})        # a refused point's value, not a number
    first.add({"key": "c", "axis.plan.seed": True})
    frame = pd.read_parquet(first.path).set_index("key")
    assert sorted(frame.index) == ["a", "b", "c"]                  # neither writer lost the other's rows
    assert list(frame.loc[["a", "b", "c"], "axis.plan.seed"]) == ["1", "abc", "True"]


def test_a_band_of_expectations_on_one_metric_passes_only_when_all_pass(tmp_path, built_fmus):
    from harness.campaign.engine import execute_run

    plan = PLAN.read_text() + '\n[[expect]]\nmetric = "lvn_raw.recall"\nop = "<="\nvalue = 0.5\n'
    (tmp_path / "plan.toml").write_text(plan)
    write(tmp_path, f'[campaign]\nname = "band"\nplans = ["plan.toml"]\nstore = "{tmp_path / "s"}"\n')
    (run,) = load_campaign(tmp_path / "campaign.toml").runs
    row = execute_run(run, "band", None)
    assert row["m.lvn_raw.recall"] == 1.0 and row["pass.lvn_raw.recall"] is False


def test_a_search_finer_than_the_axis_can_be_cut_still_ends(tmp_path, capsys, built_fmus):
    path = tiny(tmp_path, SEARCH.replace("tolerance = 0.1", "tolerance = 1e-300"), extra='design = "search"')
    assert harness_main(["campaign", str(path), "--workers", "2", "--no-progress"]) == 0
    import pandas as pd

    (row,) = pd.read_parquet(tmp_path / "store" / "breakpoints.parquet").to_dict("records")
    assert row["outcome"] == "flipped" and row["probes"] < 80
    assert row["low_passes"] and not row["high_passes"]


def test_stored_errors_run_again_when_asked(tmp_path, capsys, built_fmus):
    import pandas as pd

    path = tiny(tmp_path, SEEDS)
    campaign = load_campaign(path)
    store = ResultStore(tmp_path / "store")
    store.add({"key": campaign.runs[0].key, "verdict": "error", "reason": "the run did not come back"})
    assert harness_main(["campaign", str(path), "--no-progress"]) == 1     # the stored error is judged
    assert "1 stored before, 1 ran now" in capsys.readouterr().out
    assert harness_main(["campaign", str(path), "--no-progress", "--retry-errors"]) == 0
    assert "1 ran now" in capsys.readouterr().out
    assert set(pd.read_parquet(store.path)["verdict"]) <= {"pass", "fail"}


def test_a_scheduler_that_does_not_answer_is_one_line_and_exit_2(tmp_path, capsys, built_fmus):
    path = tiny(tmp_path, SEEDS)
    assert harness_main(["campaign", str(path), "--scheduler", f"tcp://127.0.0.1:{_free_port()}",
                         "--no-progress"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "no Dask scheduler answers" in error[0]
