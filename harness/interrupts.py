"""SIGINT and SIGTERM as one interrupt: raised as KeyboardInterrupt only where a run may stop (loading, its steps),
held back while a log write must finish, and once delivered every later signal is ignored until the outputs are
written. One `INTERRUPTS` per process (signals are per process); the handler and the regions act in the main
thread only (elsewhere they are no-ops)."""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def install_handlers(handlers: dict) -> dict:
    """Install `handlers` (signal -> function); the handlers they replace, for `restore_handlers`."""
    return {signum: signal.signal(signum, handler) for signum, handler in handlers.items()}


def restore_handlers(previous: dict, ignore: bool = False) -> None:
    """Put back what `install_handlers` replaced (SIG_IGN for each with `ignore`); a handler set outside Python
    (None) goes back as SIG_DFL."""
    for signum, handler in previous.items():
        signal.signal(signum, signal.SIG_IGN if ignore else signal.SIG_DFL if handler is None else handler)


class Interrupts:
    """`received` counts the signals since `installed()`; the first one is `pending` until it is delivered (raised
    as KeyboardInterrupt where the code is `open` and no write `hold`s it) or `taken` by the code that records the
    interruption; after that every signal is only counted."""

    def __init__(self) -> None:
        self.received = 0
        self.pending = False
        self.delivered = False
        self.open = True            # may a signal raise here (outside a write)?
        self.hold = 0               # writes in progress (the recorder counts this itself: it is on the hot path)
        self._depth = 0
        self._previous: dict[int, object] = {}
        self._main = threading.main_thread().ident

    # --- the handler ---------------------------------------------------------------------------------------------
    def _handle(self, signum, frame) -> None:
        self.received += 1
        if self.delivered:
            return                  # finishing: ignored until every output is written
        self.pending = True
        self.deliver()

    def deliver(self) -> None:
        """Raise the pending interrupt now if the code may stop here (open, no write in progress, main thread)."""
        if self.pending and self.open and not self.hold and threading.get_ident() == self._main:
            self.pending = False
            self.delivered = True
            raise KeyboardInterrupt

    def take(self) -> bool:
        """Whether any signal came since `installed()`; a pending one counts as delivered from now on (its
        interruption is recorded by the caller, not raised). Off the main thread: False, and nothing changes."""
        if threading.get_ident() != self._main:
            return False
        if self.pending:
            self.pending = False
            self.delivered = True
        return self.received > 0

    # --- regions -------------------------------------------------------------------------------------------------
    @contextmanager
    def installed(self, ending: bool = False) -> Iterator["Interrupts"]:
        """Handle SIGINT and SIGTERM for the block (a no-op when already installed or off the main thread); the
        outermost exit restores the previous handlers and forgets what was received — or, with `ending` (the
        process exits after the block) and a signal received, ignores them, so that a late one cannot kill the
        interpreter while it shuts down."""
        if self._depth == 0 and threading.get_ident() != self._main:
            yield self
            return
        if self._depth == 0:
            self._previous = install_handlers({s: self._handle for s in SIGNALS})
        self._depth += 1
        try:
            yield self
        finally:
            self._depth -= 1
            if self._depth == 0:
                restore_handlers(self._previous, ignore=ending and self.received > 0)
                # forget what was received; not `hold`: a recorder in another thread may be mid-write
                self.received, self.pending, self.delivered, self.open = 0, False, False, True

    @contextmanager
    def interruptible(self) -> Iterator[None]:
        """A signal raises KeyboardInterrupt inside the block (at once if one came before it)."""
        if threading.get_ident() != self._main:
            yield
            return
        before, self.open = self.open, True
        try:
            self.deliver()
            yield
        finally:
            self.open = before

    @contextmanager
    def shielded(self) -> Iterator[None]:
        """A signal inside the block waits; it is raised after the block if the code around it is open (call
        `take()` inside to record it instead)."""
        with self.waiting():
            yield
        if threading.get_ident() == self._main:
            self.deliver()

    @contextmanager
    def waiting(self) -> Iterator[None]:
        """A signal inside the block waits for the next region that takes it (`interruptible()`, `deliver()`)."""
        if threading.get_ident() != self._main:
            yield
            return
        before, self.open = self.open, False
        try:
            yield
        finally:
            self.open = before

    @contextmanager
    def held(self) -> Iterator[None]:
        """A write that must finish whole (the recorder's hot path does the same inline)."""
        self.hold += 1
        try:
            yield
        finally:
            self.hold -= 1
        self.deliver()


INTERRUPTS = Interrupts()
