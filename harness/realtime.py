"""Real-time pacing for acceptance runs: steps start on absolute deadlines from the monotonic clock (wait to just
before the deadline, then spin) and every step's lateness is kept. The process's real-time settings (SCHED_FIFO,
CPU affinity, locked memory, no collection pauses) are buscontract.rtprocess's, which a DUT process shares."""
from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np


SPIN_NS = 200_000                 # the last 200 µs before a deadline are spun: a sleep's wake-up is later than that
LATENESS_BINS_US = (0, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000)


class Pacer:
    """Step n starts at start + n·h on the monotonic clock. `wait(n)` hands the time before the deadline to `idle`
    (the rig receives frames there; None sleeps), spins the last SPIN_NS, and records how late step n started and
    how long step n-1's own work took (from its start to this wait). A step that starts more than a step late moves
    every later deadline back by the whole steps it lost (`dropped_deadlines`), so a stall is followed by steps at
    the rate again, not by a burst of them. A late step is the rig's when the work before it ran past its deadline
    on the CPU (its thread's CPU time was at least half the wall time it took); else it is the host's: a wake-up
    or a spin it delayed, or the CPU it took away during the work."""

    def __init__(self, step_ns: int, steps: int, idle: Callable[[float], None] | None = None,
                 clock: Callable[[], int] = time.monotonic_ns, cpu_clock: Callable[[], int] = time.thread_time_ns):
        self.step_ns = step_ns
        self.idle = idle or time.sleep
        self.clock = clock
        self.cpu_clock = cpu_clock
        self.lateness_ns = np.zeros(steps, dtype=np.int64)
        self.work_ns = np.zeros(steps, dtype=np.int64)     # step n's work: from its start to the wait for n+1
        self.start_ns = 0
        self.steps = 0
        self.dropped_deadlines = 0        # whole steps the deadlines moved back after stalls
        self.late_by_work = 0             # late steps after the rig's own work overran their deadline on the CPU
        self._step_started = self._step_cpu = 0

    def start(self) -> None:
        self.start_ns = self.clock() + self.step_ns     # one step's grace: the first deadline is not already due

    def elapsed_ns(self) -> int:
        """Time since step 0's deadline: the run's clock (negative before it)."""
        return self.clock() - self.start_ns

    def wait(self, n: int) -> None:
        deadline = self.start_ns + (n + self.dropped_deadlines) * self.step_ns
        clock = self.clock
        entered = clock()
        work, work_cpu = entered - self._step_started, self.cpu_clock() - self._step_cpu    # step n-1's
        if n:
            self.work_ns[n - 1] = work
        while (remaining := deadline - clock()) > SPIN_NS:
            self.idle((remaining - SPIN_NS) / 1e9)
        while clock() < deadline:
            pass
        self._step_started = started = clock()
        self._step_cpu = self.cpu_clock()
        lateness = started - deadline
        self.lateness_ns[n] = lateness
        if lateness > self.step_ns:
            self.dropped_deadlines += lateness // self.step_ns
            self.late_by_work += n > 0 and entered >= deadline and 2 * work_cpu >= work
        self.steps = n + 1

    def summary(self) -> dict[str, Any]:
        """The lateness summary of the steps made, the deadlines dropped, and where the late steps came from: the
        step work's p50, p99 and max [s] (the last step's work is not waited on: not counted), the late steps after
        the rig's own work overran, and the others (the host's)."""
        made = self.steps
        work = self.work_ns[:max(made - 1, 0)] / 1e9
        lateness = lateness_summary(self.lateness_ns[:made], self.step_ns)
        summary = {**lateness, "dropped_deadlines": self.dropped_deadlines, "late_steps_rig": self.late_by_work,
                   "late_steps_host": lateness.get("late_steps", 0) - self.late_by_work}
        if len(work):
            summary.update(step_work_p50=float(np.percentile(work, 50)), step_work_p99=float(np.percentile(work, 99)),
                           step_work_max=float(work.max()))
        return summary


def lateness_summary(lateness_ns: np.ndarray, step_ns: int) -> dict[str, Any]:
    """p50, p99, max [s], the steps later than one step, and the histogram (µs bins) of a run's step lateness."""
    if not len(lateness_ns):
        return {}
    seconds = lateness_ns / 1e9
    late = int(np.count_nonzero(lateness_ns > step_ns))
    counts, _ = np.histogram(lateness_ns / 1e3, bins=[*LATENESS_BINS_US, np.inf])
    return {"lateness_p50": float(np.percentile(seconds, 50)), "lateness_p99": float(np.percentile(seconds, 99)),
            "lateness_max": float(seconds.max()), "late_steps": late,
            "late_step_fraction": late / len(lateness_ns),
            "lateness_histogram_us": {f"{low}-{high}" if high != np.inf else f">{low}": int(count) for low, high, count
                                      in zip(LATENESS_BINS_US, [*LATENESS_BINS_US[1:], np.inf], counts)}}


def bare_loop(step_ns: int, steps: int) -> Pacer:
    """The yardstick: the same sleep-and-spin pacing with no work in the step (bench/bench_realtime.py)."""
    pacer = Pacer(step_ns, steps)
    pacer.start()
    for n in range(steps):
        pacer.wait(n)
    return pacer
