"""SYNC → command latency measured on the wire, from the stamped frames of a CAN log: a DUT's commands between
two of its heartbeats answer the SYNC whose counter the second heartbeat echoes, so each answered step gives the
time from that SYNC to the step's first command frame."""
from __future__ import annotations

from typing import Iterable

import can
import numpy as np

from buscontract.sync import SyncConvention


class AnswerLatency:
    """A log listener (called with every stamped frame, in log order): collects one latency [s] per answered
    step in `latencies`. Only frames of the main bus count (the diag channel shares ids)."""

    def __init__(self, convention: SyncConvention, command_ids: Iterable[int], channel: int = 1):
        self.convention = convention
        self.sync_id, self.heartbeat_id = convention.sync.frame_id, convention.heartbeat.frame_id
        self.command_ids = frozenset(command_ids)
        self.channel = channel
        self._sync_at: dict[int, float] = {}         # SYNC counter -> when the latest SYNC with it went out
        self._first_command: float | None = None
        self.latencies: list[float] = []

    def __call__(self, message: can.Message) -> None:
        if message.is_error_frame or (message.channel is not None and message.channel != self.channel):
            return
        frame_id = message.arbitration_id
        if frame_id == self.sync_id:
            self._sync_at[self.convention.decode_sync(bytes(message.data)).counter] = message.timestamp
        elif frame_id in self.command_ids:
            if self._first_command is None:
                self._first_command = message.timestamp
        elif frame_id == self.heartbeat_id:
            self._heartbeat(message)

    def _heartbeat(self, message: can.Message) -> None:
        heartbeat = self.convention.decode_heartbeat(bytes(message.data))
        first, self._first_command = self._first_command, None
        if not heartbeat.ready or first is None:
            return
        sent = self._sync_at.get(heartbeat.sync_counter)
        if sent is not None and first >= sent:
            self.latencies.append(first - sent)

    def summary(self) -> dict[str, float]:
        if not self.latencies:
            return {}
        values = np.asarray(self.latencies)
        return {"sync_command_latency_p50": float(np.percentile(values, 50)),
                "sync_command_latency_p99": float(np.percentile(values, 99)),
                "sync_command_latency_max": float(values.max()), "answered_steps": len(values)}


def log_answer_latency(messages: Iterable[can.Message], meter: AnswerLatency) -> AnswerLatency:
    """The same measurement over a log read back (harness.bus.recorder.read_log)."""
    for message in messages:
        meter(message)
    return meter
