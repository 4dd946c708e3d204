"""The command line of a DUT in its own process (`python -m <node module> --bus hub`): open the bus a spec names,
build the node on a SYNC stepper, announce it until the rig's first SYNC, step it on every SYNC until the rig falls
silent. Exit 0; 1 with one line if no rig came within the join timeout or the bus went away (the hub died); 2 with
one line on bad input."""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Callable, Sequence

import can

from buscontract.busspec import BusOpenError, open_bus
from buscontract.contract import ContractError
from buscontract.rtprocess import asked_for
from buscontract.sync import JoinTimeout, run_on_sync

NodeFactory = Callable[[Any, argparse.Namespace, dict[str, Any]], Any]   # (stepper bus, arguments, config) -> node
ContractKey = str | Callable[[dict[str, Any]], str]   # the node's contract key, or how its config decides it


def run_dut_process(prog: str, description: str | None, build: NodeFactory,
                    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
                    argv: Sequence[str] | None = None, *, contract: ContractKey) -> int:
    """`contract`: the contract key the node speaks (a packaged contract's name or a DBC path), or a function of
    the node's config giving it; the DUT module names it, this module names no robot."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--bus", default="hub", help="bus spec (default: the rig's hub on 127.0.0.1)")
    parser.add_argument("--config", default="{}", help="JSON object of the node's config keys")
    parser.add_argument("--phase", type=float, default=0.0005, help="DUT phase within a step [s]")
    parser.add_argument("--join-timeout", type=float, default=60.0,
                        help="give up if no rig sends SYNC this long after start [s] (default 60)")
    parser.add_argument("--idle-timeout", type=float, default=10.0,
                        help="after the first SYNC: stop after this long without SYNC [s] (default 10)")
    parser.add_argument("--runs", type=_positive, default=1, metavar="N",
                        help="serve N runs one after another, a fresh node for each (a run ends when no SYNC comes "
                             "for --idle-timeout; the node then announces itself again); default 1")
    parser.add_argument("--realtime", action="store_true",
                        help="ask for SCHED_FIFO, locked memory and no garbage-collection pauses (for a rig that "
                             "paces by the wall clock); what the machine refuses is said on stderr")
    parser.add_argument("--cpu", type=int, default=None, metavar="N", help="--realtime: pin the process to CPU N")
    if add_arguments is not None:
        add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        config = json.loads(args.config)
        if not isinstance(config, dict):
            raise ValueError(f"--config {args.config!r}: expected a JSON object")
        key = contract(config) if callable(contract) else contract
        bus = open_bus(args.bus, "dut")
    except (ValueError, BusOpenError) as error:
        print(f"{prog}: {error}", file=sys.stderr)
        return 2
    try:
        with asked_for(args.realtime, lambda line: print(f"{prog}: {line}", file=sys.stderr), cpu=args.cpu):
            for served in range(1, args.runs + 1):
                steps = run_on_sync(lambda stepper: build(stepper, args, config), bus, key,
                                    round(args.phase * 1e9), args.idle_timeout, args.join_timeout)
                if args.runs > 1:
                    print(f"{prog}: run {served} of {args.runs}: {steps} steps", file=sys.stderr, flush=True)
    except JoinTimeout as error:
        done = f" after {served - 1} of {args.runs} runs" if args.runs > 1 else ""
        print(f"{prog}: {args.bus}: {error}{done}", file=sys.stderr)
        return 1
    except can.CanError as error:      # the hub closed the connection (it died), or the interface failed
        print(f"{prog}: {args.bus}: the bus went away: {error}", file=sys.stderr)
        return 1
    except (ValueError, ContractError) as error:
        print(f"{prog}: {error}", file=sys.stderr)
        return 2
    finally:
        bus.shutdown()
    if args.runs == 1:
        print(f"{prog}: {steps} steps", file=sys.stderr)
    return 0


def _positive(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: a whole number of runs, at least 1")
    return int(text)

