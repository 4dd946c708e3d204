"""`harness run`, `harness plan schema`, `harness golden update` and `harness report`: plans in, verdicts out.
Exit 0 all passed, 1 any failed, 2 bad input (one line, no traceback), 3 a run ended in error or was interrupted.
A signal (SIGINT/SIGTERM) stops loading or a run's steps; everything after (scoring, result.json, report, JUnit)
is written whole, and further signals are ignored until it is (harness.interrupts)."""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import stat
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

from buscontract.busspec import BusOpenError, parse_bus_spec
from harness.bus.faults import BusFaultError
from harness.bus.mapping import MappingError
from harness.plan.loaded import LoadedPlan
from harness.plan.loader import PlanError, load_plan
from harness.outputs.sinks import write_outputs
from harness.plan.schema import json_schema
from harness.result import Result, read_result_json, write_result_json
from harness.dut_loader import DutLoadError
from harness.interrupts import INTERRUPTS
from harness.runner import RunOptions, check_runnable, execute_plan, run_plan
from harness.sensors.kinds import SensorSpecError

BAD_INPUT = (PlanError, DutLoadError, BusOpenError, BusFaultError, MappingError, SensorSpecError, ValueError)
EXIT = {"pass": 0, "fail": 1, "error": 3}
LOG_FORMATS = ("blf", "log", "asc")     # harness.bus.recorder.FORMATS: BLF, candump, ASC


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plans", nargs="+", metavar="PLAN", help="test plan TOML files")
    parser.add_argument("--out", default="out", metavar="DIR", help="output folder (default ./out)")
    parser.add_argument("--bus", default="lockstep", metavar="SPEC",
                        help="lockstep (default), hub[:HOST:PORT] or interface:channel[?bitrate=…]")
    parser.add_argument("--seed", type=int, default=None, help="override every plan's seed")
    parser.add_argument("--dut", choices=["external"], default=None,
                        help="run against a DUT in another process on --bus (it steps on SYNC)")
    parser.add_argument("--heartbeat-timeout", type=float, default=5.0, metavar="S",
                        help="external DUT: seconds to wait for each heartbeat (default 5)")
    parser.add_argument("--realtime", action="store_true",
                        help="pace the steps by the wall clock (as a plan's `mode = \"realtime\"`): the rig never "
                             "waits for the DUT, and each step's lateness is measured")
    parser.add_argument("--cpu", type=int, default=None, metavar="N",
                        help="real time: pin the run to CPU N (default: the last CPU it may use)")
    parser.add_argument("--log-format", choices=LOG_FORMATS, default="blf",
                        help="the CAN log: can.blf (default), can.log (candump, for `cantools decode`) or can.asc")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--reference-path", action="store_true",
                        help="run every part of the step in its Python reference (the lockstep bus, the plant side) "
                             "even where the compiled one could (the outputs are the same; timing.path says which "
                             "ran)")


def _options(args: argparse.Namespace) -> RunOptions:
    spec = parse_bus_spec(args.bus)
    cpu = getattr(args, "cpu", None)
    if cpu is not None and cpu not in os.sched_getaffinity(0):
        raise ValueError(f"--cpu {cpu}: not a CPU this process may run on "
                         f"({', '.join(map(str, sorted(os.sched_getaffinity(0))))})")
    if args.dut == "external" and spec.kind == "lockstep":
        raise ValueError("--dut external needs a bus another process can join: --bus hub (or a real interface)")
    return RunOptions(bus=args.bus, seed=args.seed, dut=args.dut, out_dir=args.out,
                      heartbeat_timeout=args.heartbeat_timeout, progress=not args.no_progress,
                      log_format=getattr(args, "log_format", "blf"),
                      reference_path=getattr(args, "reference_path", False),
                      realtime=getattr(args, "realtime", False), cpu=getattr(args, "cpu", None))


def summary_line(result: Result) -> str:
    rtf = result.timing.get("realtime_factor")
    speed = f", {rtf:.2g}x real time" if rtf and rtf == rtf else ""
    tail = f": {result.reason}" if result.reason else ""
    return f"{result.verdict.upper():5s} {result.plan} ({result.timing.get('simulated_time', 0):g} s{speed}){tail}"


def main_run(args: argparse.Namespace) -> int:
    with INTERRUPTS.installed() as interrupts:
        return _main_run(args, interrupts)


def _main_run(args: argparse.Namespace, interrupts) -> int:
    try:
        options = _options(args)
    except BAD_INPUT as error:
        print(f"harness run: {error}", file=sys.stderr)
        return 2
    return run_plans(args, options, interrupts, Path(args.out))[0]


def run_plans(args: argparse.Namespace, options: RunOptions, interrupts, out: Path,
              prog: str = "harness run") -> tuple[int, list[tuple[LoadedPlan, Result]]]:
    """Load every plan of `args.plans` (all refused before any runs), run them into `out`, one summary line each;
    the exit code (as `harness run`'s) and each plan that ran with its result."""
    loaded: list[LoadedPlan] = []
    path = args.plans[0]
    try:
        with interrupts.interruptible():          # importing a plan's DUT module can take seconds
            for path in args.plans:
                loaded.append(load_plan(path))
                check_runnable(loaded[-1], options)     # refused before any plan runs, not half-way
                _check_unique_name(loaded)
    except BAD_INPUT as error:
        print(f"{prog}: {error}", file=sys.stderr)
        return 2, []
    except KeyboardInterrupt:
        return _interrupted_while_loading(path, args, out), []
    # from here a signal stops only a run's steps (Run.execute); scoring and every output are written whole; the
    # operator's e-stop (SIGUSR1/SIGUSR2) is taken from the first plan to the last output
    from harness.operator_estop import BUTTON

    with interrupts.shielded(), BUTTON.armed():
        worst = 0
        results = []
        for plan in loaded:
            _announce_external_dut(plan, options)
            if options.realtime or plan.plan.plan.mode == "realtime":
                print(f"{prog}: {plan.plan.plan.name} runs in real time; the operator's e-stop: `harness estop "
                      f"{os.getpid()}` (release: --release)", file=sys.stderr, flush=True)
            try:
                result = run_plan(plan, options)
            except BAD_INPUT as error:
                print(f"{prog}: {error}", file=sys.stderr)
                return 2, list(zip(loaded, results))
            write_outputs(result, out)
            results.append(result)
            print(summary_line(result), flush=True)
            worst = max(worst, EXIT[result.verdict])
            if interrupts.received:
                break
        if len(results) > 1:
            from harness.outputs.junit import write_junit
            write_junit(results, out / "junit.xml")
        if interrupts.take():
            left = len(loaded) - len(results)
            if left:
                print(f"{prog}: interrupted: {left} plan{'s' if left > 1 else ''} not run", file=sys.stderr)
                worst = EXIT["error"]
        return worst, list(zip(loaded, results))


def _check_unique_name(loaded: list[LoadedPlan]) -> None:
    """Each plan writes out/<plan.name>/: two plans of one name would overwrite each other's outputs."""
    newest = loaded[-1]
    for earlier in loaded[:-1]:
        if earlier.plan.plan.name == newest.plan.plan.name:
            raise ValueError(f"{newest.path}: plan.name: {newest.plan.plan.name!r} is also the name of "
                             f"{earlier.path}: their outputs would share one folder")


def _announce_external_dut(loaded: LoadedPlan, options: RunOptions) -> None:
    """Before a run waits for an external DUT: the one command that starts it (stderr)."""
    if (options.dut or loaded.plan.dut.node) != "external":
        return
    from harness.dut_command import dut_bus, dut_command
    from harness.runner import external_bus_spec

    spec = external_bus_spec(options.bus, loaded.robot.bus)     # an FD robot's DUT joins as FD too
    command = dut_command(loaded, spec, options.realtime or loaded.plan.plan.mode == "realtime")
    where = dut_bus(spec)
    if command is None:
        print(f"harness run: {loaded.plan.plan.name} waits for its DUT on {where} (the plan and its robot name no "
              f"DUT node to start)", file=sys.stderr, flush=True)
        return
    print(f"harness run: {loaded.plan.plan.name} waits for its DUT on {where}; start it with:\n  {command}",
          file=sys.stderr, flush=True)


_PLAN_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")     # the schema's plan.name, so the folder is safe


def _interrupted_while_loading(path: str, args: argparse.Namespace, out: Path) -> int:
    """A signal while loading `path`: one line, exit 3, and out/<name>/result.json saying so if the file names
    its plan."""
    reason = "interrupted while loading the plan"
    print(f"harness run: {path}: {reason}", file=sys.stderr)
    try:
        info = Path(path).stat()
        if not stat.S_ISREG(info.st_mode) or info.st_size > 1 << 20:   # as the loader: no FIFO, nothing huge
            return EXIT["error"]
        raw = Path(path).read_bytes()
        data = tomllib.loads(raw.decode("utf-8"))
        name = data["plan"]["name"]
        seed = data["plan"].get("seed", 0) if args.seed is None else args.seed
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError, AttributeError):
        return EXIT["error"]
    if not isinstance(name, str) or not _PLAN_NAME.match(name):
        return EXIT["error"]
    from harness.result import _git_commit

    result = Result(name, str(path), hashlib.sha256(raw).hexdigest(), "error", reason,
                    seed if isinstance(seed, int) else 0, [], [], {}, {"git": _git_commit()})
    write_outputs(result, out)
    print(summary_line(result), flush=True)
    return EXIT["error"]


def main_schema(args: argparse.Namespace) -> int:
    print(json.dumps(json_schema(), indent=2))
    return 0


def main_golden_update(args: argparse.Namespace) -> int:
    from harness import golden
    from harness.outputs.report import render_report
    from harness.result import build_result

    try:
        loaded = load_plan(args.plan, golden_must_exist=False)   # it writes the golden file
        if loaded.plan.golden is None:
            raise PlanError(f"{args.plan}: golden: the plan has no [golden] section")
        options = RunOptions(out_dir=args.out, progress=False)
        record = execute_plan(loaded, options)
    except BAD_INPUT as error:
        print(f"harness golden update: {error}", file=sys.stderr)
        return 2
    if record.verdict_error:
        print(f"harness golden update: the run ended in error: {record.verdict_error}", file=sys.stderr)
        return 3
    path, previous = golden.update(record.traces, loaded.plan.golden, loaded.path)
    result = build_result(loaded, options, record)
    folder = write_outputs(result, Path(args.out))
    spec = result.golden or {}
    (folder / "report.html").write_text(render_report(read_result_json(folder / "result.json"), record.traces,
                                                      golden_old=previous, golden_spec=spec, step=result.step))
    report = ("report with the previous curves dashed" if previous is not None else
              "report (there were no previous curves)")
    print(f"golden: wrote {path} ({len(loaded.plan.golden.signals)} signals); {report}: {folder / 'report.html'}")
    return 0


def main_report(args: argparse.Namespace) -> int:
    from harness.outputs.report import report_from_files

    path = Path(args.result)
    try:
        result = read_result_json(path)
    except (OSError, json.JSONDecodeError) as error:
        print(f"harness report: {path}: {error}", file=sys.stderr)
        return 2
    out = path.with_name("report.html")
    out.write_text(report_from_files(result, result.get("golden"), step=result.get("step", 0.001)))
    print(out)
    return 0
