"""A process's real-time settings, asked for where the machine permits them and reported where it refuses:
SCHED_FIFO, CPU affinity, locked memory, and no garbage-collection pauses. The rig's real-time runs, the hub and a
DUT process (`--realtime`) all take them from here."""
from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

FIFO_PRIORITY = 50                # a DUT process, the hub: mid-range, above ordinary work, below the kernel's threads
RIG_PRIORITY = 60                 # the paced rig above them: on a shared CPU it preempts them at its deadline
_MCL_CURRENT = 1
PIN_LAST = -1                     # `cpu`: the last CPU the process may use, away from CPU 0's interrupts


@dataclass
class RealtimeSettings:
    """What the run asked of the OS and what it got; `as_dict()` goes into result.json's timing."""

    sched_fifo: bool = False
    affinity: list[int] = field(default_factory=list)
    memory_locked: bool = False
    gc_disabled: bool = False
    refused: dict[str, str] = field(default_factory=dict)    # setting -> why the machine refused it

    def as_dict(self) -> dict[str, Any]:
        return {"sched_fifo": self.sched_fifo, "affinity": list(self.affinity), "memory_locked": self.memory_locked,
                "gc_disabled": self.gc_disabled, "refused": dict(self.refused)}


class RealtimeProcess:
    """Asks for the real-time settings on entry and gives them back on exit (a context manager). `cpu` pins the
    process to one CPU (PIN_LAST: the last one it may use; None: no pinning). `pause_gc = False` keeps the garbage
    collector: a process that runs for hours (the hub) must collect its cycles; a run or a DUT ends."""

    def __init__(self, cpu: int | None = PIN_LAST, priority: int = FIFO_PRIORITY, pause_gc: bool = True):
        self.cpu, self.priority, self.pause_gc = cpu, priority, pause_gc
        self.settings = RealtimeSettings()
        self._saved: dict[str, Any] = {}

    def __enter__(self) -> RealtimeSettings:
        try:
            return self._ask()
        except BaseException:        # a signal half-way: give back what was already taken
            self.__exit__(None, None, None)
            raise

    def _ask(self) -> RealtimeSettings:
        self._fifo()
        if self.cpu is not None:
            self._pin()
        self._lock_memory()
        if self.pause_gc:
            gc.collect()
            gc.freeze()            # what exists now is never scanned again: no collection pause inside the loop
            gc.disable()
            self.settings.gc_disabled = True
        return self.settings

    def __exit__(self, *exc) -> None:
        if self.settings.gc_disabled:
            gc.enable()
            gc.unfreeze()
        if self.settings.memory_locked:
            _libc().munlockall()
        if "affinity" in self._saved:
            os.sched_setaffinity(0, self._saved["affinity"])
        if "policy" in self._saved:
            os.sched_setscheduler(0, self._saved["policy"], os.sched_param(self._saved["priority"]))

    def _fifo(self) -> None:
        try:
            policy, priority = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
        except (OSError, AttributeError) as error:
            self.settings.refused["sched_fifo"] = _why(error)
            return
        self._saved.update(policy=policy, priority=priority)
        self.settings.sched_fifo = True

    def _pin(self) -> None:
        try:
            allowed = os.sched_getaffinity(0)
            cpu = max(allowed) if self.cpu == PIN_LAST else self.cpu
            os.sched_setaffinity(0, {cpu})
        except (OSError, AttributeError, ValueError) as error:
            self.settings.refused["affinity"] = _why(error)
            return
        self._saved["affinity"] = allowed
        self.settings.affinity = [cpu]

    def _lock_memory(self) -> None:
        libc = _libc()
        # What the process holds now, not what it allocates later (MCL_FUTURE): a Python process allocates as it
        # goes, and each later arena would then be faulted in whole at once (the arm's DUT stalled 6 ms at its
        # controller's first sample, and the watchdog tripped).
        if libc is None or libc.mlockall(_MCL_CURRENT) != 0:
            errno = ctypes.get_errno() if libc is not None else 0
            self.settings.refused["memory_locked"] = os.strerror(errno) if errno else "no C library to call mlockall"
            return
        self.settings.memory_locked = True


def _libc():
    name = ctypes.util.find_library("c")
    return ctypes.CDLL(name, use_errno=True) if name else None


def _why(error: Exception) -> str:
    return error.strerror if isinstance(error, OSError) and error.strerror else str(error)


@contextlib.contextmanager
def asked_for(asked: bool, report: Callable[[str], None], **settings: Any) -> Iterator[RealtimeSettings | None]:
    """A command's `--realtime`: the settings (RealtimeProcess's keywords) while the block runs, each refusal told
    to `report` as one line; without `asked`, nothing."""
    if not asked:
        yield None
        return
    with RealtimeProcess(**settings) as got:
        for name, why in got.refused.items():
            report(f"--realtime: {name} refused: {why}")
        yield got
