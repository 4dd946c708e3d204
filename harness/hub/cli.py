"""`harness bus hub`: the hub in the foreground until SIGINT/SIGTERM (exit 0), 2 with one line on bad input."""
from __future__ import annotations

import argparse
import logging
import signal
import sys

import time
import tomllib
from pathlib import Path

from buscontract.contract import ContractError, load_database
from buscontract.rtprocess import asked_for
from harness.bus.faults import as_frame_filter, build_bus_faults
from harness.bus.recorder import Recorder
from harness.hub.core import DEFAULT_CHANNEL, DEFAULT_PORT, Hub

PROG = "harness bus hub"


def _port(text: str) -> int:
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port {text!r} is not an integer") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port {value} is outside 0..65535")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", type=_port, default=DEFAULT_PORT,
                        help=f"TCP port of the socketcand endpoint (default {DEFAULT_PORT}; 0 picks a free one)")
    parser.add_argument("--slcan", action="store_true",
                        help="also serve an SLCAN adapter on a pseudo-terminal (its path is printed)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="loopback address to listen on (default 127.0.0.1; other addresses are refused)")
    parser.add_argument("--record", metavar="LOG",
                        help="write every broadcast frame to LOG (.blf, .asc or candump .log)")
    parser.add_argument("--faults", metavar="TOML",
                        help="bus faults to apply: [[fault]] tables as in a test plan (message = DBC message of "
                             "--robot, kind = drop | reorder | corrupt | frozen | silence, start/end in s of hub "
                             f"time); they act on channel {DEFAULT_CHANNEL} (the main bus) only")
    parser.add_argument("--robot", help="whose bus contract names the --faults messages (needed with --faults)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the faults' random streams (default 0)")
    parser.add_argument("--realtime", action="store_true",
                        help="ask for SCHED_FIFO and locked memory, for rigs that pace by the wall clock (what the "
                             "machine refuses is said on stderr)")


def main_hub(args: argparse.Namespace) -> int:
    """Run the hub until SIGINT/SIGTERM; prints ``hub: socketcand on HOST:PORT`` (and ``slcan: PATH``)."""
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.WARNING, format="%(message)s", stream=sys.stderr)
    host = getattr(args, "host", None) or "127.0.0.1"
    port = getattr(args, "port", None)
    port = DEFAULT_PORT if port is None else port
    try:
        recorder = Recorder(args.record) if getattr(args, "record", None) else None
        frame_filter = _fault_filter(args) if getattr(args, "faults", None) else None
        hub = Hub(host=host, port=port, slcan=bool(getattr(args, "slcan", False)), frame_filter=frame_filter,
                  listeners=[recorder] if recorder else [], filter_channels=[DEFAULT_CHANNEL])
        hub.open()
    except (ValueError, ContractError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{PROG}: cannot listen on {host}:{port}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    previous = {}

    def _stop(signum, frame):
        hub.request_stop()

    for sig in (signal.SIGINT, signal.SIGTERM):        # before the address is printed: a stop may follow at once
        previous[sig] = signal.signal(sig, _stop)
    try:
        print(f"hub: socketcand on {hub.address}", flush=True)
        if hub.slcan_path:
            print(f"slcan: {hub.slcan_path}", flush=True)
        # a hub runs for hours and its clients' buffers form cycles: its collector keeps running
        with asked_for(getattr(args, "realtime", False), _say, cpu=None, pause_gc=False):
            hub.run()
    except Exception as exc:
        print(f"{PROG}: the hub failed: {exc!r}", file=sys.stderr)
        return 3
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if recorder is not None:
            recorder.close()
    stats = hub.stats()
    print(f"hub: stopped; {stats['received']} frames received, {stats['broadcast']} broadcast, "
          f"{stats['dropped']} dropped", file=sys.stderr, flush=True)
    return 0


def _fault_filter(args: argparse.Namespace):
    """The hub's frame filter from a TOML file of [[fault]] tables (ValueError subclasses name file and key)."""
    path = Path(args.faults)
    if not getattr(args, "robot", None):
        raise ValueError("--faults needs --robot: the robot whose bus contract names the messages")
    try:
        specs = tomllib.loads(path.read_text()).get("fault", [])
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise ValueError(f"{path}: {error}") from None
    from harness.robot import find_robot       # the description names the contract (packaged or a DBC path)

    ids = {m.name: m.frame_id for m in load_database(find_robot(args.robot).contract).messages}
    built = build_bus_faults(specs, ids, None, args.seed)
    if built.wire or built.floods:
        raise ValueError(f"{path}: bit_errors and babbling act on the wire timing: use them on the lockstep bus")
    started = time.monotonic_ns()
    return as_frame_filter(built.send, lambda: time.monotonic_ns() - started)


def _say(line: str) -> None:
    print(f"{PROG}: {line}", file=sys.stderr)
