"""The rig's safety functions between the DUT's commands and the plant: a heartbeat watchdog, command-limit
interlocks (min, max, rate per command signal, from the robot description's `[safety]`) and the e-stop. Each acts
on the plant's input buffer after the actuator node has written the step's commands and before the plant steps, so
the same code guards the compiled and the Python plant side, in lockstep and in real time."""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Callable, MutableSequence, Sequence

log = logging.getLogger(__name__)
ACTIONS = ("clamp", "safe_state")
NS_PER_S = 1_000_000_000


class WatchdogTrip(RuntimeError):
    """The heartbeat watchdog tripped and the plan says the run ends there (the reason names the time)."""


@dataclass(frozen=True)
class CommandLimit:
    """One command signal's interlock: its value must lie in [minimum, maximum] and change by at most `rate` per
    second; a violation is clamped or puts the plant in its safe state (`action`)."""

    signal: str
    minimum: float = -math.inf
    maximum: float = math.inf
    rate: float = math.inf
    action: str = "clamp"


@dataclass(frozen=True)
class SafetySpec:
    """A robot's safety functions (its description's `[safety]`): the watchdog's heartbeat cycles and the command
    limits. No `[safety]`: no watchdog and no interlocks."""

    watchdog_cycles: int = 0                   # 0: no heartbeat watchdog
    limits: tuple[CommandLimit, ...] = ()


def parse_safety(value: object, fail: Callable[[str, str], None]) -> SafetySpec:
    """The robot description's `[safety]` table; `fail(key, reason)` raises the description's error."""
    if value is None:
        return SafetySpec()
    if not isinstance(value, dict):
        fail("safety", "a table")
    unknown = set(value) - {"watchdog_cycles", "limits"}
    if unknown:
        fail(f"safety.{sorted(unknown)[0]}", "unknown key")
    cycles = value.get("watchdog_cycles", 0)
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 0:
        fail("safety.watchdog_cycles", "a whole number of heartbeat cycles ≥ 1 (0: no watchdog)")
    limits = value.get("limits", {})
    if not isinstance(limits, dict):
        fail("safety.limits", "a table of command signals, each {min, max, rate, action}")
    return SafetySpec(cycles, tuple(_limit(signal, entry, fail) for signal, entry in limits.items()))


def _limit(signal: str, entry: object, fail) -> CommandLimit:
    key = f"safety.limits.{signal}"
    if not isinstance(entry, dict):
        fail(key, "a table {min, max, rate, action}")
    unknown = set(entry) - {"min", "max", "rate", "action"}
    if unknown:
        fail(f"{key}.{sorted(unknown)[0]}", "unknown key")
    numbers = {}
    for name in ("min", "max", "rate"):
        number = entry.get(name)
        if number is None:
            continue
        if isinstance(number, bool) or not isinstance(number, (int, float)) or not math.isfinite(number):
            fail(f"{key}.{name}", f"{number!r} is not a finite number")
        numbers[name] = float(number)
    if not numbers:
        fail(key, "give at least one of min, max, rate")
    if numbers.get("min", -math.inf) >= numbers.get("max", math.inf):
        fail(f"{key}.max", f"{numbers['max']:g} must exceed min {numbers['min']:g}")
    if numbers.get("rate", 1.0) <= 0.0:
        fail(f"{key}.rate", "a rate limit must be positive [unit/s]")
    action = entry.get("action", "clamp")
    if action not in ACTIONS:
        fail(f"{key}.action", f"{action!r} is not one of {', '.join(ACTIONS)}")
    return CommandLimit(signal, numbers.get("min", -math.inf), numbers.get("max", math.inf),
                        numbers.get("rate", math.inf), action)


@dataclass
class _Guarded:
    limit: CommandLimit
    target: int                 # the plant input the signal feeds
    step_change: float          # the largest change one step may make (rate × h)
    applied: float              # what the plant got last step


@dataclass
class SafetyCounts:
    watchdog_trips: int = 0
    limit_violations: int = 0          # command samples outside a limit (each signal, each step)
    interlock_trips: int = 0           # violations whose action put the plant in its safe state
    estops: int = 0
    commands_blocked: int = 0          # steps in which the e-stop kept a changed command from the plant
    held_steps: int = 0                # steps the plant spent in the safe state these functions put it in
    silent_after_estop: int = 0        # e-stop releases after which the DUT did not command again in time

    def as_metrics(self, watchdog: bool, step: float) -> dict[str, float]:
        out = {"safety.limit_violations": float(self.limit_violations),
               "safety.safe_state_time": self.held_steps * step,
               "safety.silent_after_estop": float(self.silent_after_estop),
               "safety.interlock_trips": float(self.interlock_trips), "safety.estops": float(self.estops),
               "safety.commands_blocked": float(self.commands_blocked)}
        if watchdog:
            out["safety.watchdog_trips"] = float(self.watchdog_trips)
        return out


@dataclass
class _SafeState:
    """Why the plant is held and what it is held at (captured when it was entered)."""

    reasons: set[str] = field(default_factory=set)
    values: list[tuple[int, float]] = field(default_factory=list)


class SafetySupervisor:
    """Guards the plant's inputs each step: `heartbeat()` feeds the watchdog with each fresh heartbeat the rig
    sees; `step(t_ns, estop)` then applies the interlocks, the e-stop and the safe state to `inputs` in place.
    The safe state holds inputs at plant outputs or sets them to constants (`safe_values()`, the mapping's
    `[safe_state]`), captured once on entry and rewritten every step while it lasts, so no DUT command reaches the
    plant meanwhile. A watchdog trip lasts until the next fresh heartbeat (`on_watchdog = "continue"`) or ends the
    run (`"end"`); an interlock's safe state lasts to the end of the run (a DUT that commanded outside the robot's
    limits is not trusted again in it); an e-stop lasts until it is released."""

    def __init__(self, spec: SafetySpec, guarded: Sequence[tuple[CommandLimit, int]], inputs: MutableSequence[float],
                 safe_values: Callable[[], list[tuple[int, float]]], step_ns: int, watchdog: bool,
                 on_watchdog: str = "end"):
        self.inputs = inputs
        self.safe_values = safe_values
        self.step_ns = step_ns
        self.watchdog_ns = spec.watchdog_cycles * step_ns if watchdog else 0
        self.on_watchdog = on_watchdog
        self._guarded = [_Guarded(limit, target, limit.rate * step_ns / NS_PER_S, inputs[target])
                         for limit, target in guarded]
        self.counts = SafetyCounts()
        self._held = _SafeState()
        self._last_heartbeat_ns = 0
        self._fresh = False

    @property
    def watchdog(self) -> bool:
        return self.watchdog_ns > 0

    @property
    def in_safe_state(self) -> bool:
        return bool(self._held.reasons)

    def heartbeat(self) -> None:
        """A fresh heartbeat (ready, its counter moved on) reached the rig in this step."""
        self._fresh = True

    def step(self, t_ns: int, estop: bool) -> None:
        self._watch(t_ns)
        self._estop(t_ns, estop)
        if not self._held.reasons:
            self._interlock(t_ns)
        if self._held.reasons:
            self._hold()
        for guarded in self._guarded:
            guarded.applied = self.inputs[guarded.target]

    def _watch(self, t_ns: int) -> None:
        if not self.watchdog_ns:
            return
        if self._fresh:
            self._fresh = False
            self._last_heartbeat_ns = t_ns
            self._leave("watchdog")
            return
        if t_ns - self._last_heartbeat_ns >= self.watchdog_ns and "watchdog" not in self._held.reasons:
            self.counts.watchdog_trips += 1
            log.warning("t=%.6f s: no fresh DUT heartbeat for %d cycles: the watchdog puts the plant in its safe "
                        "state", t_ns / 1e9, self.watchdog_ns // self.step_ns)
            self._enter("watchdog")
            if self.on_watchdog == "end":
                raise WatchdogTrip(f"the heartbeat watchdog tripped at t = {t_ns / 1e9:.3f} s (no fresh DUT "
                                   f"heartbeat for {self.watchdog_ns // self.step_ns} cycles)")

    def _estop(self, t_ns: int, active: bool) -> None:
        held = "estop" in self._held.reasons
        if active and not held:
            self.counts.estops += 1
            log.warning("t=%.6f s: e-stop: no DUT command reaches the plant until it is released", t_ns / 1e9)
            self._enter("estop")
        elif held and not active:
            self._leave("estop")

    def _interlock(self, t_ns: int) -> None:
        inputs = self.inputs
        for guarded in self._guarded:
            value, limit = inputs[guarded.target], guarded.limit
            if value != value:      # a not-available command: the plant keeps what it had
                allowed = guarded.applied
            else:
                allowed = _within(_within(value, limit.minimum, limit.maximum),
                                  guarded.applied - guarded.step_change, guarded.applied + guarded.step_change)
            if allowed == value:
                continue
            self.counts.limit_violations += 1
            if limit.action == "clamp":
                inputs[guarded.target] = allowed
                continue
            self.counts.interlock_trips += 1
            log.warning("t=%.6f s: command %s = %g outside its limits: the interlock puts the plant in its safe "
                        "state", t_ns / 1e9, limit.signal, value)
            self._enter("interlock")
            return

    def _enter(self, reason: str) -> None:
        if not self._held.reasons:
            self._held.values = self.safe_values()
        self._held.reasons.add(reason)

    def _leave(self, reason: str) -> None:
        self._held.reasons.discard(reason)

    def _hold(self) -> None:
        inputs, blocked = self.inputs, False
        self.counts.held_steps += 1
        for target, value in self._held.values:
            blocked = blocked or inputs[target] != value
            inputs[target] = value
        if blocked and "estop" in self._held.reasons:
            self.counts.commands_blocked += 1


def _within(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value
