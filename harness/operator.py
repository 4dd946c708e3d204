"""The operator above the DUT: sends the plan's goal as the contract's goal message (its parameters fill the
message's signals by name, buscontract.goals), the enable at the start, the e-stop frame at its DBC cycle (and at
once when an e-stop is pressed or released), tap mode beside a motion goal, and the setpoints of a streamed goal at
its message's cycle."""
from __future__ import annotations

import can

from buscontract.codec import codecs_for
from buscontract.e2e import E2ESender
from buscontract.frames import codec_flags, frame_io
from buscontract.goals import GoalMessage, goal_messages
from harness.plan.schema import EStop, OperatorSection

NS_PER_S = 1_000_000_000


class OperatorNode:
    def __init__(self, bus: can.BusABC, contract: str, goal: OperatorSection, estops: list[EStop] = (),
                 button=None):
        self.bus = bus
        self._send_frame, _ = frame_io(bus)
        self.goal = goal
        self.goals = goal_messages(contract)
        codecs = codecs_for(contract)
        self._senders = {name: E2ESender(codecs[g.message.name]) for name, g in self.goals.items()}
        self._frames = {name: self._frame_of(g, goal) for name, g in self.goals.items()
                        if name in ("enable", goal.goal) and name != "estop" and not g.streamed}
        if goal.tap is not None:
            self._frames["tap"] = self._encode("tap", goal.tap)
        self._stream = self.goals[goal.goal] if self.goals[goal.goal].streamed else None
        self._estop_cycle_ns = self.goals["estop"].cycle_ns if "estop" in self.goals else 0
        self.goal_at_ns = round(goal.at * NS_PER_S)
        self._sent_goal = False
        self._stopped = False          # the e-stop goal: pressed for good
        self._estops = [(round(e.at * NS_PER_S), None if e.release is None else round(e.release * NS_PER_S))
                        for e in estops]
        self.estopped = False          # the e-stop is pressed now (the goal's, one of the plan's, or the operator's)
        self.button = button           # the operator's own (harness.operator_estop), or None

    def _frame_of(self, message: GoalMessage, goal: OperatorSection) -> bytes:
        return self._encode(message.goal, goal.parameters if message.goal == goal.goal else {})

    def _encode(self, goal: str, values) -> bytes:
        physical = self.goals[goal].data_values(values)
        sender = self._senders[goal]
        return sender.encode(tuple(physical[name] for name in sender.data_signals))

    def _send(self, goal: str, data: bytes) -> None:
        codec = self._senders[goal].codec
        self._send_frame(codec.frame_id, data, codec_flags(codec))

    def step(self, now_ns: int) -> None:
        if now_ns == 0 and self.goal.enable and "enable" in self._frames:
            self._send("enable", self._frames["enable"])
        if now_ns >= self.goal_at_ns and not self._sent_goal:
            self._sent_goal = True
            self._send_goal()
        pressed = self._stopped or any(at <= now_ns and (release is None or now_ns < release)
                                       for at, release in self._estops) or (self.button is not None and
                                                                            self.button.pressed)
        edge, self.estopped = pressed != self.estopped, pressed
        if self._estop_cycle_ns and (edge or now_ns % self._estop_cycle_ns == 0):
            self._send("estop", self._senders["estop"].encode((int(pressed),)))
        stream = self._stream
        if stream is not None and now_ns >= self.goal_at_ns and now_ns % stream.cycle_ns == 0:
            self._send(stream.goal, self._encode(stream.goal, stream.row_values(self._setpoint(now_ns / NS_PER_S))))

    def _send_goal(self) -> None:
        name = self.goal.goal
        if name == "estop":
            self._stopped = True       # sent below, as the e-stop's edge
            return
        if "tap" in self._frames and name != "tap":
            self._send("tap", self._frames["tap"])
        if name != "enable" and name in self._frames:
            self._send(name, self._frames[name])

    def _setpoint(self, t_s: float) -> tuple[float, ...]:
        """Linear interpolation of the plan's [[t, value, ...], ...] (held before and after)."""
        points = self.goal.setpoints
        if t_s <= points[0][0]:
            return tuple(points[0][1:])
        for p0, p1 in zip(points, points[1:]):
            if t_s < p1[0]:
                a = (t_s - p0[0]) / (p1[0] - p0[0])
                return tuple(v0 + a * (v1 - v0) for v0, v1 in zip(p0[1:], p1[1:]))
        return tuple(points[-1][1:])
