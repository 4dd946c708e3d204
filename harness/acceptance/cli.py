"""`harness acceptance PLAN… --dut … --bus … --out pack.zip`: run plans in real time against the controller under
test and write the evidence pack (harness.acceptance.pack); `harness acceptance verify PACK.zip` checks one. Exit
codes as `harness run`'s: 0 every plan passed, 1 one failed, 2 bad input, 3 a run ended in error or was stopped."""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import shlex
import socket
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

from harness.interrupts import INTERRUPTS

PROG = "harness acceptance"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plans", nargs="+", metavar="PLAN",
                        help="acceptance plans (test_plans/acceptance/), or `verify PACK.zip` to check a pack")
    parser.add_argument("--out", default="acceptance.zip", metavar="PACK.zip",
                        help="the evidence pack to write (default ./acceptance.zip)")
    parser.add_argument("--bus", default="lockstep", metavar="SPEC",
                        help="hub[:HOST:PORT], socketcan:can0, slcan:/dev/ttyACM0, pcan:PCAN_USBBUS1, … (default: "
                             "the in-process bus, with the plan's own DUT node)")
    parser.add_argument("--dut", choices=["external"], default=None,
                        help="the controller under test is another process or a real controller on --bus")
    parser.add_argument("--runs", default=None, metavar="DIR",
                        help="keep the run folders here (default: a temporary folder, removed once packed)")
    parser.add_argument("--heartbeat-timeout", type=float, default=30.0, metavar="S",
                        help="seconds to wait for the DUT to join each plan's run (default 30: a DUT process serving "
                             "several runs announces itself again once a run has been quiet for its idle timeout)")
    parser.add_argument("--cpu", type=int, default=None, metavar="N",
                        help="pin the runs to CPU N (default: the last CPU they may use)")
    parser.add_argument("--seed", type=int, default=None, help="override every plan's seed")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-replay", action="store_true",
                        help="do not replay each run's CAN log in lockstep against the same DUT (the plan's node, "
                             "or with --dut external the DUT on --bus, which then serves one run per plan and one "
                             "replay per plan); the pack then shows no real-time/lockstep comparison")


def main(args: argparse.Namespace) -> int:
    if args.plans[0] == "verify":
        return _verify(args)
    from harness.operator_estop import BUTTON

    with INTERRUPTS.installed() as interrupts, BUTTON.armed():    # an e-stop while packing must not kill it
        return _accept(args, interrupts)


def _verify(args: argparse.Namespace) -> int:
    from harness.acceptance.verify_cli import main_verify

    if len(args.plans) != 2:
        print(f"{PROG} verify: give one pack: `{PROG} verify PACK.zip`", file=sys.stderr)
        return 2
    return main_verify(argparse.Namespace(pack=Path(args.plans[1])))


def _accept(args: argparse.Namespace, interrupts) -> int:
    from harness import run_cli

    out = Path(args.out)
    if out.suffix != ".zip" or out.is_dir():
        print(f"{PROG}: --out {out}: the pack is a .zip file", file=sys.stderr)
        return 2
    if args.runs is not None and Path(args.runs).exists() and any(Path(args.runs).iterdir()):
        print(f"{PROG}: --runs {args.runs}: not empty (the pack takes every file of its run folders: give a new "
              f"or empty folder)", file=sys.stderr)
        return 2
    args.log_format, args.reference_path, args.realtime = "blf", False, True
    try:
        options = run_cli._options(args)
    except run_cli.BAD_INPUT as error:
        print(f"{PROG}: {error}", file=sys.stderr)
        return 2
    if args.dut == "external":
        served = len(args.plans) * (1 if args.no_replay else 2)
        print(f"{PROG}: a DUT process serving these runs{'' if args.no_replay else ' and their lockstep replays'} "
              f"takes `--runs {served}`", file=sys.stderr, flush=True)
    with _run_folder(args.runs, out) as runs:
        options = replace(options, out_dir=str(runs))
        code, ran = run_cli.run_plans(args, options, interrupts, runs, prog=PROG)
        results = [result for _, result in ran]
        stopped = any(result.reason == "interrupted" for result in results)
        if len(results) < len(args.plans) or stopped:     # refused or interrupted: a partial pack is no evidence
            if results:
                kept = f"; the runs that ended are in {runs}" if args.runs is not None else ""
                print(f"{PROG}: {len(results)} of {len(args.plans)} plans ran: no pack written{kept}",
                      file=sys.stderr)
            return code
        from harness.acceptance.pack import write_pack

        with interrupts.shielded():          # but for each replay's wait on the DUT, which an interrupt ends
            if not args.no_replay:
                if interrupts.take():        # a signal as the last run's outputs were written: no replay waits
                    print(f"{PROG}: interrupted: the runs are packed without their replays", file=sys.stderr)
                else:
                    _replay(ran, runs, args, interrupts)
            before = interrupts.received
            write_pack([runs / result.plan for result in results], out, _provenance(args, results))
            interrupts.take()                # a signal while packing: the pack is whole, the signal is only said
            late = interrupts.received > before
        print(f"{PROG}: wrote {out} ({len(results)} plan{'s' if len(results) > 1 else ''}); check it with "
              f"`{PROG} verify {out}`")
        if late:
            print(f"{PROG}: interrupted while packing: the pack was written whole", file=sys.stderr)
        return code


def _replay(ran: list, runs: Path, args: argparse.Namespace, interrupts) -> None:
    """Each run's CAN log replayed in lockstep against the same DUT (harness.replay), into replay.json: the plan's
    node in this process, or with `--dut external` the DUT on the bus, which joins each replay as it joined each
    run. A run that cannot be replayed says why on stderr and goes into the pack without one; an interrupt ends
    the replays (they wait on the DUT) and the pack is written with those done."""
    from harness.replay import write_replay

    judged = [(loaded, result) for loaded, result in ran if result.verdict != "error"]
    for index, (loaded, result) in enumerate(judged):
        try:
            with interrupts.interruptible():
                comparison = _replay_one(loaded, runs / result.plan, args, len(ran))
        except KeyboardInterrupt:
            print(f"{PROG}: interrupted: {len(judged) - index} run{'s' if len(judged) - index > 1 else ''} not "
                  f"replayed", file=sys.stderr)
            return
        except _NoDut as missing:
            left = len(judged) - index - 1
            print(f"{PROG}: {missing}" + (f" ({left} more replay{'s' if left > 1 else ''} not tried)" if left else ""),
                  file=sys.stderr)
            return
        if comparison is None:
            continue
        write_replay(runs / result.plan, comparison)
        print(f"{PROG}: {result.plan} replayed in lockstep against {comparison.against}: {comparison.differences} "
              f"difference{'' if comparison.differences == 1 else 's'} in {comparison.steps} steps", flush=True)


class _NoDut(RuntimeError):
    """No DUT joined a replay on the bus: the replays after it would wait as long for nothing."""


def _replay_one(loaded, folder: Path, args: argparse.Namespace, plans: int):
    """One run's replay (None, said on stderr, when it cannot be had)."""
    from harness.replay import ReplayAborted, ReplayError, replay_on_bus, replay_run

    try:
        if args.dut == "external":
            return replay_on_bus(folder, loaded, args.bus, args.heartbeat_timeout)
        return replay_run(folder, loaded)
    except ReplayError as error:
        print(f"{PROG}: no replay: {error}", file=sys.stderr)
    except ReplayAborted as error:
        print(f"{PROG}: no replay: {error}", file=sys.stderr)
        if not error.joined:
            raise _NoDut(f"a DUT process serves a run and a replay per plan: start it with `--runs {2 * plans}`, "
                         f"or pack with --no-replay") from None
    except Exception as error:         # the DUT node raised: the runs are evidence still, the pack goes on
        print(f"{PROG}: no replay of {folder.name}: the node failed: {type(error).__name__}: {error}",
              file=sys.stderr)
    return None


class _run_folder:
    """The runs' folder: the user's (kept), or a temporary one beside the pack (removed after)."""

    def __init__(self, keep: str | None, pack: Path):
        self.keep, self.pack = keep, pack
        self._temporary: tempfile.TemporaryDirectory | None = None

    def __enter__(self) -> Path:
        if self.keep is not None:
            Path(self.keep).mkdir(parents=True, exist_ok=True)
            return Path(self.keep)
        self.pack.parent.mkdir(parents=True, exist_ok=True)
        self._temporary = tempfile.TemporaryDirectory(prefix=".acceptance-", dir=self.pack.parent)
        return Path(self._temporary.name)

    def __exit__(self, *exc) -> None:
        if self._temporary is not None:
            self._temporary.cleanup()


def _provenance(args: argparse.Namespace, results: list) -> dict[str, Any]:
    """Who ran what where: the command, the commit, the host, the bus and DUT, and each plan's real-time settings
    and DUT version (each plan's own provenance block — FMU and DBC hashes — the pack adds)."""
    from harness.result import _git_commit

    return {
        "command": shlex.join(["harness", "acceptance", *sys.argv[2:]]) if sys.argv[1:2] == ["acceptance"]
        else shlex.join(["harness", "acceptance", *args.plans]),
        "written_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "git": _git_commit(),
        "host": {"name": socket.gethostname(), "platform": platform.platform(), "machine": platform.machine(),
                 "cpus": os.cpu_count(), "python": platform.python_version()},
        "bus": args.bus, "dut": args.dut or "the plans' own nodes, in process",
        "dut_versions": sorted({str(r.dut.get("version")) for r in results if r.dut.get("version")}),
        "realtime": {r.plan: r.timing.get("realtime", {}) for r in results},
    }
