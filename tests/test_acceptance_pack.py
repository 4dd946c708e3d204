"""The acceptance evidence pack on synthetic run folders: the requirements matrix, the zip's contents and manifest
(checked with hashlib and sha256sum, not with the code under test), reproducible bytes, atomic writing, verify
and its command line."""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from harness.acceptance import pack as pack_module
from harness.acceptance.matrix import NO_ID, matrix_html, matrix_json, overall_verdict, requirements_matrix
from harness.acceptance.pack import MANIFEST, verify_pack, write_pack
from harness.acceptance.verify_cli import add_verify_arguments, main_verify

PROVENANCE = {"git": "0123abc", "host": "rig-7", "realtime": {"policy": "SCHED_FIFO", "priority": 80},
              "dut_version": "1.4.2"}


def measurement(name, value, op=None, limit=None, passed=None, id=None, unit="1"):
    margin = None if op is None or value is None else (value - limit if op.startswith(">") else limit - value)
    return {"name": name, "value": value, "unit": unit, "op": op, "limit": limit, "passed": passed, "id": id,
            "margin": margin}


def result(plan, verdict, measurements, reason=""):
    return {"plan": plan, "plan_path": f"test_plans/{plan}.toml", "plan_sha256": "0" * 64, "verdict": verdict,
            "reason": reason, "seed": 7, "measurements": measurements, "events": [], "timing": {"wall": 1.0},
            "provenance": {"git": "0123abc", "fmu_sha256": "f" * 64, "dbc_sha256": "d" * 64,
                           "versions": {"python": "3.11"}, "dut_version": "1.4.2"},
            "artifacts": {}, "tags": [], "dut": {"node": "x:Y"}}


RESULTS = [
    result("alpha", "pass", [measurement("mo.recall", 1.0, ">=", 1.0, True, "REQ-DET-01"),
                             measurement("bus.load_max", 0.3, "<", 0.7, True, "REQ-BUS-01"),
                             measurement("dim.recall", 1.0, ">=", 0.6, True),
                             measurement("truth.episodes", 3.0)]),
    result("beta", "fail", [measurement("mo.recall", 0.5, ">=", 1.0, False, "REQ-DET-01"),
                            measurement("mo.latency_median", 0.01, "<=", 0.05, True, "REQ-DET-02", "s")],
           reason="mo.recall = 0.5 (required >= 1) [REQ-DET-01]"),
    result("gamma", "error", [measurement("mo.latency_median", None, "<=", 0.05, False, "REQ-DET-02", "s"),
                              measurement("lw.recall", float("nan"), ">=", 1.0, False)],
           reason="DUT timeout"),
]


def run_folder(root: Path, data: dict) -> Path:
    folder = root / data["plan"]
    (folder / "extra").mkdir(parents=True)
    (folder / "result.json").write_text(json.dumps(data, indent=2))
    (folder / "plan.toml").write_text(f'[plan]\nname = "{data["plan"]}"\n')
    (folder / "report.html").write_text(f"<html>{data['plan']}</html>")
    (folder / "can.blf").write_bytes(hashlib.sha256(data["plan"].encode()).digest() * 64)
    (folder / "extra" / "note.txt").write_text("nested files are packed too\n")
    return folder


@pytest.fixture
def folders(tmp_path) -> list[Path]:
    return [run_folder(tmp_path / "runs", data) for data in RESULTS]


@pytest.fixture
def packed(tmp_path, folders) -> Path:
    return write_pack(folders, tmp_path / "out" / "pack.zip", PROVENANCE)


def entries(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def rebuilt(source: Path, target: Path, replace: dict[str, bytes | None]) -> Path:
    """source's entries with some replaced (bytes), dropped (None) or added: a pack someone tampered with."""
    contents = entries(source)
    contents.update(replace)
    with zipfile.ZipFile(target, "w") as archive:
        for name, data in contents.items():
            if data is not None:
                archive.writestr(name, data)
    return target


# --- the requirements matrix ---------------------------------------------------------------------------------

def test_the_matrix_maps_each_requirement_to_its_checks_in_every_plan():
    rows = {row.requirement: row for row in requirements_matrix(RESULTS)}
    assert list(rows) == ["REQ-BUS-01", "REQ-DET-01", "REQ-DET-02", NO_ID]        # sorted, "(no id)" last
    det = rows["REQ-DET-01"]
    assert [(c.plan, c.plan_verdict, c.measurement, c.value, c.op, c.limit, c.passed) for c in det.checks] == [
        ("alpha", "pass", "mo.recall", 1.0, ">=", 1.0, True), ("beta", "fail", "mo.recall", 0.5, ">=", 1.0, False)]
    assert det.checks[1].margin == -0.5 and det.verdict == "fail"
    assert rows["REQ-BUS-01"].verdict == "pass"
    assert rows["REQ-DET-02"].verdict == "error"          # beta's check passed, but gamma erred on it
    assert [c.measurement for c in rows[NO_ID].checks] == ["dim.recall", "lw.recall"]
    assert rows[NO_ID].verdict == "error"
    names = {c.measurement for row in rows.values() for c in row.checks}
    assert "truth.episodes" not in names                  # reported only: nothing was required of it
    assert overall_verdict(RESULTS, rows.values()) == "error"
    assert overall_verdict(RESULTS[:2], requirements_matrix(RESULTS[:2])) == "fail"


def test_a_requirement_in_an_erred_plan_is_an_error_even_when_its_checks_passed():
    erred = result("delta", "error", [measurement("mo.recall", 1.0, ">=", 1.0, True, "REQ-DET-01")])
    assert [row.verdict for row in requirements_matrix([RESULTS[0], erred])] == ["pass", "error", "pass"]


def test_the_matrix_as_json_has_no_nan_and_as_html_escapes():
    data = matrix_json(requirements_matrix(RESULTS))
    json.dumps(data, allow_nan=False)
    no_id = next(row for row in data if row["requirement"] == NO_ID)
    lw = next(c for c in no_id["checks"] if c["measurement"] == "lw.recall")
    assert lw["value"] is None and lw["passed"] is False
    hostile = result("<b>plan</b>", "pass", [measurement("a<script>", 1.0, "<", 2.0, True, "REQ-<x>&")])
    table = matrix_html(requirements_matrix([hostile]))
    assert table.startswith("<table>") and table.endswith("</table>")
    assert "<script>" not in table and "<b>" not in table
    assert "a&lt;script&gt;" in table and "REQ-&lt;x&gt;&amp;" in table and "&lt; 2" in table


# --- the pack -------------------------------------------------------------------------------------------------

def test_the_pack_holds_every_run_file_the_documents_and_a_manifest_of_them(packed, folders):
    contents = entries(packed)
    for folder in folders:
        for path in (p for p in folder.rglob("*") if p.is_file()):
            name = f"runs/{folder.name}/{path.relative_to(folder).as_posix()}"
            assert contents.pop(name) == path.read_bytes()
    manifest = contents.pop(MANIFEST).decode()
    assert sorted(contents) == ["index.html", "provenance.json", "requirements.json"]
    lines = manifest.splitlines()
    listed = [line.split("  ", 1)[1] for line in lines]
    assert listed == sorted(listed) and len(lines) == len(entries(packed)) - 1
    for line in lines:
        digest, name = line.split("  ", 1)
        assert digest == hashlib.sha256(entries(packed)[name]).hexdigest()


def test_the_pack_documents_provenance_requirements_and_an_index(packed, folders):
    contents = entries(packed)
    provenance = json.loads(contents["provenance.json"])
    assert {k: provenance[k] for k in PROVENANCE} == PROVENANCE
    beta = provenance["plans"]["beta"]
    assert beta["provenance"] == RESULTS[1]["provenance"]
    assert beta["plan_file"] == "runs/beta/plan.toml"
    assert beta["plan_sha256"] == hashlib.sha256((folders[1] / "plan.toml").read_bytes()).hexdigest()
    requirements = json.loads(contents["requirements.json"])
    assert requirements["verdict"] == "error"
    assert requirements["requirements"] == matrix_json(requirements_matrix(RESULTS))
    index = contents["index.html"].decode()
    assert "ERROR" in index and "href='runs/alpha/report.html'" in index and "DUT timeout" in index
    assert "SCHED_FIFO" in index and "REQ-DET-02" in index and "<script src" not in index


def test_the_manifest_passes_sha256sum(tmp_path, packed):
    if shutil.which("sha256sum") is None:
        pytest.skip("no sha256sum on this machine")
    unpacked = tmp_path / "unpacked"
    with zipfile.ZipFile(packed) as archive:
        archive.extractall(unpacked)
    check = subprocess.run(["sha256sum", "-c", "--strict", MANIFEST], cwd=unpacked, capture_output=True, text=True)
    assert check.returncode == 0, check.stdout + check.stderr
    assert check.stdout.count(": OK") == len(entries(packed)) - 1


def test_equal_inputs_give_identical_bytes_with_fixed_dates_and_modes(tmp_path, packed, folders):
    for path in folders[0].rglob("*"):
        os.utime(path, (1_700_000_000, 1_700_000_000))     # other file times; the order of the folders too
    (folders[0] / "can.blf").chmod(0o600)
    again = write_pack(list(reversed(folders)), tmp_path / "again.zip", dict(reversed(PROVENANCE.items())))
    assert again.read_bytes() == packed.read_bytes()
    with zipfile.ZipFile(packed) as archive:
        infos = archive.infolist()
    assert [i.filename for i in infos] == sorted(i.filename for i in infos)
    assert {(i.date_time, i.external_attr >> 16) for i in infos} == {((1980, 1, 1, 0, 0, 0), 0o100644)}


def test_an_interrupted_write_leaves_the_previous_pack_and_no_temporary_file(tmp_path, packed, folders,
                                                                            monkeypatch):
    before = packed.read_bytes()

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(pack_module, "_copy_entry", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_pack(folders[:1], packed, PROVENANCE)
    assert packed.read_bytes() == before
    assert [p.name for p in packed.parent.iterdir()] == ["pack.zip"]


def test_bad_run_folders_are_value_errors_naming_them(tmp_path, folders):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="empty: not a run folder"):
        write_pack([folders[0], empty], tmp_path / "p.zip", PROVENANCE)
    twin = tmp_path / "twin"
    shutil.copytree(folders[0], twin)
    with pytest.raises(ValueError, match="'alpha' is in two run folders"):
        write_pack([folders[0], twin], tmp_path / "p.zip", PROVENANCE)
    assert not (tmp_path / "p.zip").exists()


# --- verify ---------------------------------------------------------------------------------------------------

def test_a_fresh_pack_verifies(packed):
    report = verify_pack(packed)
    assert report.ok and report.matched == len(entries(packed)) - 1
    assert report.changed == report.missing == report.unlisted == report.problems == []


def test_verify_names_a_changed_a_missing_and_an_unlisted_file(tmp_path, packed):
    result_json = entries(packed)["runs/alpha/result.json"].replace(b'"pass"', b'"fail"', 1)
    changed = verify_pack(rebuilt(packed, tmp_path / "changed.zip", {"runs/alpha/result.json": result_json}))
    assert not changed.ok and changed.changed == ["runs/alpha/result.json"]
    assert changed.missing == changed.unlisted == changed.problems == []
    missing = verify_pack(rebuilt(packed, tmp_path / "missing.zip", {"runs/beta/can.blf": None}))
    assert not missing.ok and missing.missing == ["runs/beta/can.blf"] and missing.changed == []
    unlisted = verify_pack(rebuilt(packed, tmp_path / "unlisted.zip", {"runs/beta/late.txt": b"added later"}))
    assert not unlisted.ok and unlisted.unlisted == ["runs/beta/late.txt"] and unlisted.changed == []


def test_verify_reports_problems_not_tracebacks(tmp_path, packed):
    not_zip = tmp_path / "pack.zip.txt"
    not_zip.write_text("not a zip\n")
    for path in (not_zip, tmp_path / "absent.zip", tmp_path):
        report = verify_pack(path)
        assert not report.ok and len(report.problems) == 1 and str(path) in report.problems[0]
    no_manifest = verify_pack(rebuilt(packed, tmp_path / "bare.zip", {MANIFEST: None}))
    assert not no_manifest.ok and no_manifest.problems == [f"no {MANIFEST} in the zip"]
    manifest = entries(packed)[MANIFEST].decode().splitlines()
    manifest[2] = "not a hash  index.html"
    broken = verify_pack(rebuilt(packed, tmp_path / "broken.zip", {MANIFEST: "\n".join(manifest).encode() + b"\n"}))
    assert not broken.ok and len(broken.problems) == 1 and f"{MANIFEST} line 3:" in broken.problems[0]


# --- the command line -----------------------------------------------------------------------------------------

def verify(path: Path) -> int:
    parser = argparse.ArgumentParser()
    add_verify_arguments(parser)
    return main_verify(parser.parse_args([str(path)]))


def test_the_cli_exits_0_1_2(tmp_path, packed, capsys):
    files = len(entries(packed)) - 1
    assert verify(packed) == 0
    assert capsys.readouterr().out == f"OK: {files} files match {MANIFEST}\n"
    tampered = rebuilt(packed, tmp_path / "t.zip", {"runs/alpha/result.json": b"{}", "runs/alpha/x": b"",
                                                    "runs/gamma/can.blf": None})
    assert verify(tampered) == 1
    assert capsys.readouterr().out.splitlines() == ["changed: runs/alpha/result.json", "missing: runs/gamma/can.blf",
                                                    "unlisted: runs/alpha/x"]
    not_zip = tmp_path / "n.zip"
    not_zip.write_bytes(b"PK\x03\x04 truncated")
    assert verify(not_zip) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == f"harness acceptance verify: {not_zip}: not a zip file\n"
    assert verify(tmp_path / "nowhere.zip") == 2
    assert capsys.readouterr().err == f"harness acceptance verify: {tmp_path / 'nowhere.zip'}: no such file\n"


def test_acceptance_refuses_a_runs_folder_that_holds_files_before_running(tmp_path, capsys):
    from harness.cli import main as harness

    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "stale.blf").write_bytes(b"old")
    plan = str(Path(__file__).resolve().parents[1] / "test_plans" / "acceptance" / "tendril-estop.toml")
    assert harness(["acceptance", plan, "--runs", str(runs), "--out", str(tmp_path / "pack.zip")]) == 2
    assert "--runs" in capsys.readouterr().err and not (tmp_path / "pack.zip").exists()


SHORT_REALTIME = """[plan]
name = "short-realtime"
plant = "tendril"
mode = "realtime"
duration = 0.3
seed = 3

[dut]
node = "contact.continuum:ContinuumNode"
preset = "tuned-moving"
"""


def test_an_interrupt_during_the_replays_ends_them_and_the_pack_is_written(tmp_path, monkeypatch, capsys):
    """The replays wait on the DUT; Ctrl-C there ends them, and the runs, complete, are packed without them."""
    import signal
    import time

    from harness import replay
    from harness.cli import main as harness

    def interrupted_replay(folder, loaded):
        os.kill(os.getpid(), signal.SIGINT)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:     # the signal is raised here, in the replay's interruptible region
            pass
        raise AssertionError("SIGINT was not delivered during the replay")

    monkeypatch.setattr(replay, "replay_run", interrupted_replay)
    plan = tmp_path / "short.toml"
    plan.write_text(SHORT_REALTIME)
    out = tmp_path / "pack.zip"
    assert harness(["acceptance", str(plan), "--out", str(out), "--no-progress"]) == 0
    assert "interrupted: 1 run not replayed" in capsys.readouterr().err
    names = set(entries(out))
    assert "runs/short-realtime/result.json" in names and "runs/short-realtime/replay.json" not in names
    assert verify_pack(out).ok
