"""The operator's own e-stop during a run: SIGUSR1 presses it, SIGUSR2 releases it (`kill -USR1 <pid>`, the pid the
run prints, or `harness estop PID [--release]`). It acts from the next step as the plan's e-stop does — the
operator node sends EStop, and no DUT command reaches the plant until it is released — and the run's log holds the
EStop frames, so a replay sees it where the run did. Main thread only (signals are delivered there)."""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from contextlib import contextmanager
from typing import Iterator

from harness.interrupts import install_handlers, restore_handlers

PRESS, RELEASE = signal.SIGUSR1, signal.SIGUSR2


class OperatorEStop:
    """The button: `pressed` is what the operator last did (False until a press). One per process (BUTTON): a
    press holds across a command's plans until it is released."""

    def __init__(self) -> None:
        self.pressed = False
        self.presses = 0
        self._depth = 0
        self._previous: dict = {}

    def _press(self, signum, frame) -> None:
        if not self.pressed:
            self.presses += 1
        self.pressed = True

    def _release(self, signum, frame) -> None:
        self.pressed = False

    @contextmanager
    def armed(self) -> Iterator["OperatorEStop"]:
        """Take SIGUSR1/SIGUSR2 for the block (a no-op off the main thread, and inside an armed block: a command arms
        it for all its plans, a run for its own steps), then give them back."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        if self._depth == 0:
            self._previous = install_handlers({PRESS: self._press, RELEASE: self._release})
        self._depth += 1
        try:
            yield self
        finally:
            self._depth -= 1
            if self._depth == 0:
                restore_handlers(self._previous)


BUTTON = OperatorEStop()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("pid", type=int, metavar="PID", help="the running `harness run` or `harness acceptance`")
    parser.add_argument("--release", action="store_true", help="release the e-stop instead of pressing it")


def main(args: argparse.Namespace) -> int:
    """`harness estop PID [--release]`: exit 0 sent, 2 no such process (one line)."""
    try:
        os.kill(args.pid, RELEASE if args.release else PRESS)
    except (ProcessLookupError, PermissionError) as error:
        print(f"harness estop: {args.pid}: {error.strerror or error}", file=sys.stderr)
        return 2
    print(f"harness estop: {'released' if args.release else 'pressed'} ({args.pid})")
    return 0
