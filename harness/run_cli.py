"""`harness run`, `harness plan schema`, `harness golden update` and `harness report`: plans in, verdicts out.
Exit 0 all passed, 1 any failed, 2 bad input (one line, no traceback), 3 a run ended in error."""
from __future__ import annotations

import argparse
import json
import signal
import sys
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
from harness.runner import RunOptions, execute_plan, run_plan
from harness.sensors.kinds import SensorSpecError

BAD_INPUT = (PlanError, DutLoadError, BusOpenError, BusFaultError, MappingError, SensorSpecError, ValueError)
EXIT = {"pass": 0, "fail": 1, "error": 3}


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
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _install_signal_handlers() -> None:
    def interrupt(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, interrupt)


def _options(args: argparse.Namespace) -> RunOptions:
    spec = parse_bus_spec(args.bus)
    if args.dut == "external" and spec.kind == "lockstep":
        raise ValueError("--dut external needs a bus another process can join: --bus hub (or a real interface)")
    return RunOptions(bus=args.bus, seed=args.seed, dut=args.dut, out_dir=args.out,
                      heartbeat_timeout=args.heartbeat_timeout, progress=not args.no_progress)


def summary_line(result: Result) -> str:
    rtf = result.timing.get("realtime_factor")
    speed = f", {rtf:.2g}x real time" if rtf and rtf == rtf else ""
    tail = f": {result.reason}" if result.reason else ""
    return f"{result.verdict.upper():5s} {result.plan} ({result.timing.get('simulated_time', 0):g} s{speed}){tail}"


def main_run(args: argparse.Namespace) -> int:
    _install_signal_handlers()
    try:
        options = _options(args)
        loaded = [load_plan(path) for path in args.plans]
    except BAD_INPUT as error:
        print(f"harness run: {error}", file=sys.stderr)
        return 2
    worst = 0
    results = []
    for plan in loaded:
        try:
            result = run_plan(plan, options)
        except BAD_INPUT as error:
            print(f"harness run: {error}", file=sys.stderr)
            return 2
        write_outputs(result, Path(args.out))
        results.append(result)
        print(summary_line(result), flush=True)
        worst = max(worst, EXIT[result.verdict])
        if result.reason == "interrupted":
            break
    if len(results) > 1:
        from harness.outputs.junit import write_junit
        write_junit(results, Path(args.out) / "junit.xml")
    return worst


def main_schema(args: argparse.Namespace) -> int:
    print(json.dumps(json_schema(), indent=2))
    return 0


def main_golden_update(args: argparse.Namespace) -> int:
    from harness import golden
    from harness.outputs.report import render_report
    from harness.result import build_result

    try:
        loaded = load_plan(args.plan)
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
    path, previous = golden.update(record.traces, loaded.plan.golden)
    result = build_result(loaded, options, record)
    folder = write_outputs(result, Path(args.out))
    spec = result.golden or {}
    (folder / "report.html").write_text(render_report(read_result_json(folder / "result.json"), record.traces,
                                                      golden_old=previous, golden_spec=spec, step=result.step))
    print(f"golden: wrote {path} ({len(loaded.plan.golden.signals)} signals); report with the previous curves: "
          f"{folder / 'report.html'}")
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
