"""`harness run` and `harness golden update` as the README uses them: a candump `.log` for `cantools decode` (and
`timing.path` saying where each part of the step ran), and a copied plan whose relative golden trace is written
beside the copy, never over the project's fixture."""
from __future__ import annotations

import hashlib
import io
import json
from contextlib import redirect_stdout
from pathlib import Path

import cantools

from harness.cli import main
from harness.golden import golden_path
from harness.plan.loader import load_plan
from harness.runner import RunOptions, run_plan

ROOT = Path(__file__).resolve().parents[1]
PLANS = ROOT / "test_plans" / "tendril"


def test_log_format_log_writes_a_candump_log_that_cantools_decodes(tmp_path):
    plan = PLANS / "static-taps-reference.toml"
    with redirect_stdout(io.StringIO()):
        assert main(["run", str(plan), "--out", str(tmp_path), "--log-format", "log", "--no-progress"]) == 0
    folder = tmp_path / "tendril-static-taps-reference"
    log = folder / "can.log"
    assert not (folder / "can.blf").exists()
    database = cantools.database.load_file(ROOT / "buscontract" / "dbc" / "tendril.dbc")
    decoded = []
    with log.open() as lines:
        for entry in cantools.logreader.Parser(lines):
            if entry.frame_id in [m.frame_id for m in database.messages]:
                decoded.append(database.decode_message(entry.frame_id, entry.data, decode_choices=False))
    syncs = [d for d in decoded if "SyncCounter" in d]
    assert len(syncs) == 4000 and syncs[1]["SyncCounter"] == 1
    # where each part of the step ran says why the log was not written compiled
    path = json.loads((folder / "result.json").read_text())["timing"]["path"]
    assert path["can_log"] == "python: python-can writes the log format (only BLF is compiled)"
    assert path["plant_step"] == path["codec_e2e"] == path["frame_lengths"] == "compiled"
    assert path["lockstep_bus"] == "python: the CAN log is not BLF (the compiled bus writes BLF only)"
    assert path["sensor_chain"] == path["sensor_publisher_sync"] == path["traces"] == \
        "python: the lockstep bus runs in Python (the compiled plant side queues on the compiled bus)"
    assert "timing.path" not in (folder / "report.html").read_text() and "can_log" in (folder / "report.html").read_text()


def test_a_blf_run_says_its_log_was_written_compiled(tmp_path):
    result = run_plan(load_plan(PLANS / "static-taps-reference.toml"), RunOptions(out_dir=str(tmp_path)))
    assert result.timing["path"]["can_log"] == result.timing["path"]["lockstep_bus"] == "compiled"
    assert set(result.timing["path"]) == {"plant_step", "codec_e2e", "frame_lengths", "can_log", "lockstep_bus",
                                          "sensor_chain", "sensor_publisher_sync", "traces", "actuator_receiver",
                                          "dut"}
    assert result.timing["path"]["sensor_chain"] == result.timing["path"]["traces"] == "compiled"


def test_golden_update_of_a_copied_plan_writes_beside_the_copy(tmp_path, capsys):
    fixture = golden_path(load_plan(PLANS / "golden-swing.toml").plan.golden, PLANS / "golden-swing.toml")
    assert fixture == ROOT / "fixtures" / "golden" / "tendril-golden-swing.parquet"
    before = hashlib.sha256(fixture.read_bytes()).hexdigest()
    copy = tmp_path / "golden-swing.toml"
    copy.write_text((PLANS / "golden-swing.toml").read_text())
    assert main(["golden", "update", str(copy), "--out", str(tmp_path / "out")]) == 0
    written = tmp_path / "fixtures" / "golden" / "tendril-golden-swing.parquet"
    out = capsys.readouterr().out
    assert out.startswith(f"golden: wrote {written} (") and "there were no previous curves" in out, out
    assert hashlib.sha256(fixture.read_bytes()).hexdigest() == before       # the project's fixture is untouched
    result = run_plan(load_plan(copy), RunOptions())
    assert result.verdict == "pass" and result.golden["path"] == str(written), result.reason


def test_two_plans_of_one_name_and_a_cpu_the_process_cannot_use_are_refused_before_any_run(tmp_path, capsys):
    from harness.cli import main

    plan = str(ROOT / "test_plans" / "tendril" / "static-taps.toml")
    assert main(["run", plan, plan, "--out", str(tmp_path)]) == 2
    assert "plan.name: 'tendril-static-taps' is also the name of" in capsys.readouterr().err
    assert main(["run", plan, "--realtime", "--cpu", "4096", "--out", str(tmp_path)]) == 2
    assert "--cpu 4096: not a CPU this process may run on" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
