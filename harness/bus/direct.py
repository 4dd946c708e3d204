"""A channel outside the main bus's timing model and load (the `diag` channel): frames reach every other endpoint
at once, CAN FD allowed, and every frame is offered to the listeners (recording) on its own channel number."""
from __future__ import annotations

from collections import deque
from typing import Callable

import can

from buscontract.frames import FrameEndpoint

from harness.bus.vtime import timestamp_of


class DirectChannel:
    def __init__(self, channel: int = 2):
        self.channel = channel
        self.now_ns = 0
        self.listeners: list[Callable[[can.Message], None]] = []
        self._endpoints: list[DirectEndpoint] = []

    def attach(self, name: str) -> "DirectEndpoint":
        endpoint = DirectEndpoint(name, self)
        self._endpoints.append(endpoint)
        return endpoint

    def deliver(self, sender: "DirectEndpoint", message: can.Message) -> None:
        delivered = can.Message(timestamp=timestamp_of(self.now_ns), arbitration_id=message.arbitration_id,
                                is_extended_id=message.is_extended_id, is_fd=message.is_fd,
                                bitrate_switch=message.bitrate_switch, data=message.data, channel=self.channel,
                                check=False)
        for endpoint in self._endpoints:
            if endpoint is not sender:
                endpoint.rx.append(delivered)
        for listener in self.listeners:
            listener(delivered)

    def close(self) -> None:
        for endpoint in self._endpoints:
            endpoint.shutdown()


class DirectEndpoint(FrameEndpoint, can.BusABC):
    def __init__(self, name: str, channel: DirectChannel):
        self._channel = channel
        self.rx: deque[can.Message] = deque()
        self.channel_info = f"direct:{name}"
        super().__init__(channel=name)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._channel.deliver(self, msg)

    def _recv_internal(self, timeout: float | None):
        return (self.rx.popleft() if self.rx else None), False

    def drain(self) -> list[can.Message]:
        messages = list(self.rx)
        self.rx.clear()
        return messages
