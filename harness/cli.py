"""The `harness` command line: one sub-command per job, dispatched from a table (exit 0 ok, 1 failed, 2 bad input,
3 a run or build ended in error or was interrupted). SIGINT and SIGTERM are handled from the first line of `main`
(harness.interrupts): a command stops with one line, `harness run` writes what it has first."""
from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence

from harness.interrupts import INTERRUPTS

Handler = Callable[[argparse.Namespace], int]


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage as one line and exit code 2 (its own convention, kept explicit here)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"{self.prog}: {message}", file=sys.stderr)
        raise SystemExit(2)


def _add_fmus(subparsers) -> None:
    from harness import fmus

    parser = subparsers.add_parser("fmus", help="build, list or validate the plant FMUs")
    actions = parser.add_subparsers(dest="action", required=True, parser_class=_Parser)
    build = actions.add_parser("build", help="build every FMU (FMI 3.0 and 2.0) into build/fmus/")
    build.add_argument("--verbose", action="store_true", help="show the CMake output")
    build.set_defaults(handler=fmus.main_build)
    actions.add_parser("list", help="print one FMU path per line").set_defaults(handler=fmus.main_list)
    actions.add_parser("validate", help="run fmpy's validator on every FMU").set_defaults(handler=fmus.main_validate)


def _add_bus(subparsers) -> None:
    from harness.hub import cli as hub_cli

    parser = subparsers.add_parser("bus", help="the cross-process CAN hub")
    actions = parser.add_subparsers(dest="action", required=True, parser_class=_Parser)
    hub = actions.add_parser("hub", help="bridge processes into one CAN domain (socketcand on 127.0.0.1, SLCAN)")
    hub_cli.add_arguments(hub)
    hub.set_defaults(handler=hub_cli.main_hub)


def _add_plans(subparsers) -> None:
    from harness import run_cli

    run = subparsers.add_parser("run", help="run test plans: result.json, CAN log, traces, JUnit, report.html")
    run_cli.add_run_arguments(run)
    run.set_defaults(handler=run_cli.main_run, takes_interrupts=True)   # a signal before it: its plan's result
    plan = subparsers.add_parser("plan", help="the test-plan schema")
    plan_actions = plan.add_subparsers(dest="action", required=True, parser_class=_Parser)
    plan_actions.add_parser("schema", help="print the plan schema as JSON Schema").set_defaults(
        handler=run_cli.main_schema)
    golden = subparsers.add_parser("golden", help="golden traces")
    golden_actions = golden.add_subparsers(dest="action", required=True, parser_class=_Parser)
    update = golden_actions.add_parser("update", help="run PLAN and rewrite its golden trace")
    update.add_argument("plan", metavar="PLAN")
    update.add_argument("--out", default="out", metavar="DIR")
    update.set_defaults(handler=run_cli.main_golden_update)
    report = subparsers.add_parser("report", help="rebuild report.html from a result.json")
    report.add_argument("result", metavar="RESULT")
    report.set_defaults(handler=run_cli.main_report)


def _add_campaign(subparsers) -> None:
    from harness.campaign import cli as campaign_cli

    campaign = subparsers.add_parser("campaign", help="run a campaign (plans × axes × seeds) into its result store")
    campaign_cli.add_arguments(campaign)
    campaign.set_defaults(handler=campaign_cli.main, takes_interrupts=True)


def _add_sweep(subparsers) -> None:
    from harness import sweep

    parser = subparsers.add_parser("sweep", help="score a recorded run's detectors at other thresholds (ROC points)")
    sweep.add_arguments(parser)
    parser.set_defaults(handler=sweep.main)


def _add_replay(subparsers) -> None:
    from harness import replay

    parser = subparsers.add_parser("replay", help="replay a run's CAN log in lockstep against its DUT node and "
                                                  "show where the DUT decided otherwise")
    replay.add_arguments(parser)
    parser.set_defaults(handler=replay.main)


def _add_estop(subparsers) -> None:
    from harness import operator_estop

    parser = subparsers.add_parser("estop", help="press (or --release) the operator's e-stop of a running run")
    operator_estop.add_arguments(parser)
    parser.set_defaults(handler=operator_estop.main)


def _add_acceptance(subparsers) -> None:
    from harness.acceptance import cli as acceptance_cli

    parser = subparsers.add_parser("acceptance", help="run plans in real time against the controller under test and "
                                                      "write the evidence pack; `acceptance verify PACK.zip` checks one")
    acceptance_cli.add_arguments(parser)
    parser.set_defaults(handler=acceptance_cli.main, takes_interrupts=True)


COMMANDS: tuple[Callable, ...] = (_add_fmus, _add_bus, _add_plans, _add_campaign, _add_sweep, _add_replay, _add_estop, _add_acceptance)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="harness", description="HIL test rig for contact-sensing robots")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in COMMANDS:
        add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    with INTERRUPTS.installed(ending=__name__ == "__main__" or argv is None) as interrupts:
        try:
            with interrupts.waiting():        # importing the commands: a signal waits for the command to take it
                args = build_parser().parse_args(argv)
            if not getattr(args, "takes_interrupts", False):
                interrupts.deliver()
            handler: Handler = args.handler
            return handler(args)
        except KeyboardInterrupt:
            print("harness: interrupted", file=sys.stderr)
            return 3


if __name__ == "__main__":
    raise SystemExit(main())
