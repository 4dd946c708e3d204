"""The acceptance evidence pack: one reproducible zip of run folders, their provenance, the requirements matrix and
an index page, with a MANIFEST.sha256 (`sha256sum -c` format) that proves no file changed since it was written."""
from __future__ import annotations

import hashlib
import html
import json
import os
import re
import tempfile
import zipfile
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable
from urllib.parse import quote

from harness.acceptance.matrix import RequirementRow, matrix_html, matrix_json, overall_verdict, requirements_matrix
from harness.json_values import json_safe

MANIFEST = "MANIFEST.sha256"
EPOCH = (1980, 1, 1, 0, 0, 0)          # the earliest date a zip can hold: equal inputs, equal bytes
FILE_MODE = 0o100644                   # a regular file, rw-r--r--, whatever the source's mode
UNIX = 3                               # ZipInfo.create_system: unzip applies the mode
CHUNK = 1 << 20
PLAN_FILES = ("plan.json", "plan.toml")                 # the plan as it ran, as harness.sweep reads it
_LINE = re.compile(r"([0-9a-fA-F]{64}) [ *](.+)")      # `sha256sum`: text ("  ") or binary (" *") mode
_UNLISTABLE = re.compile(r"[\\\n\r]")                  # names sha256sum would escape


@dataclass
class VerifyReport:
    ok: bool
    changed: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    unlisted: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    matched: int = 0                   # files whose hash the manifest confirms


@dataclass(frozen=True)
class _Run:
    folder: Path
    plan: str
    result: dict[str, Any]
    files: dict[str, Path]             # pack entry name -> the file it copies


def write_pack(run_folders: list[Path], out: Path, provenance: dict[str, Any]) -> Path:
    """The pack of run_folders at out (written atomically); provenance is the caller's (git, host, real-time
    settings, DUT version …) and must not use the key "plans", which holds each plan's own."""
    if "plans" in provenance:
        raise ValueError('provenance: "plans" is the pack\'s own key (each plan\'s provenance)')
    provenance = json.loads(_json(provenance, sort_keys=True))    # one key order, in the JSON and the index alike
    runs = _read_runs(run_folders)
    sources = {name: path for run in runs for name, path in run.files.items()}
    hashes = {name: _file_sha256(path) for name, path in sources.items()}
    generated = _generated(runs, provenance, hashes)
    hashes.update({name: hashlib.sha256(data).hexdigest() for name, data in generated.items()})
    generated[MANIFEST] = manifest_text(hashes).encode()
    out = Path(out)
    _write_atomically(out, lambda archive: _write_entries(archive, sources, generated, hashes))
    return out


def manifest_text(hashes: dict[str, str]) -> str:
    return "".join(f"{hashes[name]}  {name}\n" for name in sorted(hashes))


def _read_runs(folders: Iterable[Path]) -> list[_Run]:
    runs: dict[str, _Run] = {}
    for folder in folders:
        run = _read_run(Path(folder))
        if run.plan in runs:
            raise ValueError(f"plan {run.plan!r} is in two run folders: {runs[run.plan].folder} and {run.folder}")
        runs[run.plan] = run
    if not runs:
        raise ValueError("no run folders to pack")
    return [runs[plan] for plan in sorted(runs)]


def _read_run(folder: Path) -> _Run:
    result_path = folder / "result.json"
    if not result_path.is_file():
        raise ValueError(f"{folder}: not a run folder (no result.json)")
    try:
        result = json.loads(result_path.read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"{result_path}: cannot read the run's result ({error})") from None
    plan = result.get("plan") if isinstance(result, dict) else None
    if not isinstance(plan, str) or plan in ("", ".", "..") or "/" in plan or _UNLISTABLE.search(plan):
        raise ValueError(f"{result_path}: plan name {plan!r} cannot name a folder of the pack")
    files = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        relative = path.relative_to(folder).as_posix()
        if _UNLISTABLE.search(relative):
            raise ValueError(f"{path}: a file name MANIFEST.sha256 cannot list (backslash or line break)")
        files[f"runs/{plan}/{relative}"] = path
    return _Run(folder, plan, result, files)


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for chunk in iter(lambda: stream.read(CHUNK), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _generated(runs: list[_Run], provenance: dict[str, Any], hashes: dict[str, str]) -> dict[str, bytes]:
    """provenance.json, requirements.json and index.html, from the runs and the hashes of their files."""
    results = [run.result for run in runs]
    rows = requirements_matrix(results)
    verdict = overall_verdict(results, rows)
    plans = {run.plan: _plan_provenance(run, hashes) for run in runs}
    requirements = {"verdict": verdict,
                    "plans": [{"plan": r["plan"], "verdict": r.get("verdict"), "reason": r.get("reason")}
                              for r in results],
                    "requirements": matrix_json(rows)}
    return {"provenance.json": _json({**provenance, "plans": plans}, sort_keys=True),
            "requirements.json": _json(requirements),
            "index.html": _index_html(runs, rows, verdict, provenance, plans).encode()}


def _plan_provenance(run: _Run, hashes: dict[str, str]) -> dict[str, Any]:
    plan_file = next((name for name in (f"runs/{run.plan}/{p}" for p in PLAN_FILES) if name in run.files), None)
    return {"provenance": run.result.get("provenance"), "plan_file": plan_file,
            "plan_sha256": hashes.get(plan_file)}


def _json(value: Any, sort_keys: bool = False) -> bytes:
    # default=str: a caller's Path or datetime is evidence too, not a reason to lose the pack
    return (json.dumps(json_safe(value), indent=2, sort_keys=sort_keys, default=str, allow_nan=False)
            + "\n").encode()


def _index_html(runs: list[_Run], rows: list[RequirementRow], verdict: str, provenance: dict[str, Any],
                plans: dict[str, dict[str, Any]]) -> str:
    from harness.outputs.report import STYLE, dict_table   # here: verifying a pack needs no plotting stack

    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>Acceptance evidence pack</title>"
             f"<style>{STYLE}</style></head><body>",
             f"<h1>Acceptance evidence pack — <span class={verdict}>{verdict.upper()}</span></h1>",
             f"<p>{len(runs)} plan(s), {len(rows)} requirement(s). Every other file of this pack is listed in "
             f"{MANIFEST}: check it with <code>sha256sum -c {MANIFEST}</code> after unzipping, or "
             "<code>harness acceptance verify PACK.zip</code>.</p>",
             "<h2>Plans</h2>" + _plans_table(runs),
             "<h2>Requirements</h2>" + matrix_html(rows),
             _replay_section(runs),
             "<h2>Provenance</h2>" + dict_table(provenance)]
    for plan, entry in plans.items():
        parts.append(f"<h3>{html.escape(plan)}</h3>" + dict_table(
            {**(entry["provenance"] or {}), "plan file": entry["plan_file"], "plan file sha256": entry["plan_sha256"]}))
    parts.append("</body></html>")
    return "\n".join(parts)


REPLAY_FILE = "replay.json"         # harness.replay: the run's CAN log replayed in lockstep against its DUT


def _replay_section(runs: list[_Run]) -> str:
    """Where each DUT decided otherwise in real time than in lockstep on the same frames (harness.replay)."""
    rows = []
    for run in runs:
        path = run.files.get(f"runs/{run.plan}/{REPLAY_FILE}")
        if path is None:
            continue
        replay = json.loads(path.read_text())
        events = [f"{html.escape(str(e['detector']))} at {e['t']:.3f} s ({where})"
                  for where, key in (("real time only", "only_realtime"), ("lockstep only", "only_lockstep"))
                  for e in replay.get(key, [])]
        first = replay.get("first_differing_command_s")
        against = str(replay.get("against") or "the plan's node, in process")
        if replay.get("same_dut") is False:
            against += f" — not the run's DUT (version {replay.get('run_dut_version')})"
        rows.append(f"<tr><td>{html.escape(run.plan)}</td><td>{html.escape(against)}</td><td>{replay.get('steps')}</td>"
                    f"<td>{replay.get('realtime_events')} / {replay.get('lockstep_events')}</td>"
                    f"<td>{replay.get('command_steps_differing')} of {replay.get('command_steps')}"
                    f"{'' if first is None else f' (first at {first:.3f} s)'}"
                    f"{_unanswered(replay)}</td>"
                    f"<td>{'; '.join(events[:20]) or 'none'}{' …' if len(events) > 20 else ''}</td></tr>")
    if not rows:
        return ""
    return ("<h2>Real time against lockstep</h2><p>Each run's CAN log replayed in lockstep against the same DUT "
            "(the DUT process or controller on the bus, which joins the replay as it joined the run, or the plan's "
            "node built afresh in process): the steps where its commands, and the contact events it reported, "
            "differ.</p><table><tr><th>plan</th><th>replayed against</th><th>steps</th>"
            "<th>events (real time / lockstep)</th>"
            "<th>commands differing</th><th>events in one only</th></tr>" + "".join(rows) + "</table>")


def _unanswered(replay: dict[str, Any]) -> str:
    """The SYNCs one side did not answer (the run's DUT late or skipping): not compared, but shown."""
    late, lost = replay.get("unanswered_in_run") or 0, replay.get("unanswered_in_replay") or 0
    parts = [text for count, text in ((late, f"{late} SYNCs not answered within the run"),
                                      (lost, f"{lost} not answered in the replay")) if count]
    return f"; {', '.join(parts)}" if parts else ""


def _plans_table(runs: list[_Run]) -> str:
    out = ["<table><tr><th>plan</th><th>verdict</th><th>reason</th><th>files</th></tr>"]
    for run in runs:
        verdict = str(run.result.get("verdict"))
        css = verdict if verdict in ("pass", "fail") else "error"
        links = " ".join(f"<a href='{html.escape(quote(name))}'>{html.escape(name.rsplit('/', 1)[1])}</a>"
                         for name in (f"runs/{run.plan}/report.html", f"runs/{run.plan}/result.json")
                         if name in run.files)
        out.append(f"<tr><td>{html.escape(run.plan)}</td><td class={css}>{html.escape(verdict)}</td>"
                   f"<td>{html.escape(str(run.result.get('reason') or ''))}</td><td>{links}</td></tr>")
    return "".join(out) + "</table>"


def _write_atomically(out: Path, write: Callable[[zipfile.ZipFile], None]) -> None:
    """A temporary file beside out, renamed over it when complete: an interrupted write leaves no half pack."""
    out.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".part")
    try:
        with os.fdopen(descriptor, "wb") as stream:
            with zipfile.ZipFile(stream, "w", zipfile.ZIP_DEFLATED) as archive:
                write(archive)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temporary, 0o644)                 # mkstemp's 0600 would hide the pack from its reviewers
        os.replace(temporary, out)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _write_entries(archive: zipfile.ZipFile, sources: dict[str, Path], generated: dict[str, bytes],
                   hashes: dict[str, str]) -> None:
    for name in sorted(sources.keys() | generated.keys()):
        if name in generated:
            archive.writestr(_entry(name, len(generated[name])), generated[name])
        else:
            _copy_entry(archive, name, sources[name], hashes[name])


def _entry(name: str, size: int) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name, date_time=EPOCH)
    info.create_system = UNIX
    info.external_attr = FILE_MODE << 16
    info.compress_type = zipfile.ZIP_DEFLATED
    info.file_size = size                # decides ZIP64 up front, from the size alone
    return info


def _copy_entry(archive: zipfile.ZipFile, name: str, path: Path, expected: str) -> None:
    """Streamed, and hashed again on the way: a file that changed since the manifest was made stops the pack."""
    digest = hashlib.sha256()
    with path.open("rb") as source, archive.open(_entry(name, path.stat().st_size), "w") as target:
        for chunk in iter(lambda: source.read(CHUNK), b""):
            digest.update(chunk)
            target.write(chunk)
    if digest.hexdigest() != expected:
        raise ValueError(f"{path}: changed while the pack was being written")


def open_problem(path: Path) -> str | None:
    """Why path is not a readable zip file, or None when it is."""
    try:
        with zipfile.ZipFile(path) as archive:
            archive.infolist()
    except FileNotFoundError:
        return "no such file"
    except IsADirectoryError:
        return "a folder, not a zip file"
    except (zipfile.BadZipFile, EOFError, ValueError):
        return "not a zip file"
    except OSError as error:
        return error.strerror or str(error)
    return None


def verify_pack(path: Path) -> VerifyReport:
    """Every file of the pack against MANIFEST.sha256: which changed, which are missing, which are not listed."""
    problem = open_problem(path)
    if problem is not None:
        return VerifyReport(False, problems=[f"{path}: {problem}"])
    with zipfile.ZipFile(path) as archive:
        return _verify(archive)


def _verify(archive: zipfile.ZipFile) -> VerifyReport:
    names = [info.filename for info in archive.infolist() if not info.is_dir()]
    # the zip format allows a name twice, and unzip and zipfile would each pick one: neither can be vouched for
    problems = [f"{name}: in the zip {count} times" for name, count in sorted(Counter(names).items()) if count > 1]
    problems += [f"{name}: unzips outside the pack's folder" for name in sorted(set(names)) if _escapes(name)]
    if MANIFEST not in names:
        return VerifyReport(False, problems=problems + [f"no {MANIFEST} in the zip"])
    try:
        listed, malformed = parse_manifest(archive.read(MANIFEST).decode("utf-8"))
    except UnicodeDecodeError:
        return VerifyReport(False, problems=problems + [f"{MANIFEST}: not UTF-8 text"])
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError) as error:
        return VerifyReport(False, problems=problems + [f"{MANIFEST}: cannot be read ({error})"])
    report = VerifyReport(False, problems=problems + malformed)
    present = set(names)
    for name, expected in sorted(listed.items()):
        if name not in present:
            report.missing.append(name)
        elif _entry_sha256(archive, name, report) == expected:
            report.matched += 1
        else:
            report.changed.append(name)
    report.unlisted = sorted(present - listed.keys() - {MANIFEST})
    report.ok = not (report.changed or report.missing or report.unlisted or report.problems)
    return report


def _escapes(name: str) -> bool:
    return name.startswith("/") or ".." in name.split("/")


def parse_manifest(text: str) -> tuple[dict[str, str], list[str]]:
    """The manifest's {path: sha256} and a problem for each line that is not `<sha256>  <path>`."""
    lines = text.split("\n")
    if lines[-1] == "":
        lines.pop()
    listed: dict[str, str] = {}
    first_line: dict[str, int] = {}
    problems = []
    for number, line in enumerate(lines, 1):
        match = _LINE.fullmatch(line)
        if match is None:
            problems.append(f"{MANIFEST} line {number}: not '<sha256>  <path>': {line[:80]!r}")
        elif match[2] in listed:
            problems.append(f"{MANIFEST} line {number}: {match[2]} listed again (first on line "
                            f"{first_line[match[2]]})")
        else:
            listed[match[2]] = match[1].lower()
            first_line[match[2]] = number
    return listed, problems


def _entry_sha256(archive: zipfile.ZipFile, name: str, report: VerifyReport) -> str | None:
    """The entry's hash, or None (a problem noted) when it cannot be read: a bad CRC is a changed file too."""
    digest = hashlib.sha256()
    try:
        with archive.open(name) as stream:
            for chunk in iter(lambda: stream.read(CHUNK), b""):
                digest.update(chunk)
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, NotImplementedError, RuntimeError) as error:
        report.problems.append(f"{name}: cannot be read ({error})")
        return None
    return digest.hexdigest()
