"""A channel outside the main bus's timing model and load (the `diag` channel): frames reach every other endpoint
at once, CAN FD allowed, and every frame is offered to the listeners (recording) on its own channel number. Frames
travel as (arbitration_id, flags, data) (buscontract.frames); a can.Message is made only for a python-can reader
or a listener without `record_frame`."""
from __future__ import annotations

from collections import deque
from typing import Callable

import can

from buscontract.frames import BRS, EXTENDED, FD, REMOTE, Frame, frame_flags

from harness.bus.deliveries import stamped_message
from harness.bus.vtime import timestamp_of

#: what a delivered frame keeps of its sender's (the id format, FD and bit-rate switch, as it always has)
DELIVERED_FLAGS = EXTENDED | FD | BRS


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

    def deliver(self, sender: "DirectEndpoint", arbitration_id: int, flags: int, data: bytes) -> None:
        """To every other endpoint, and to every listener, at the channel's time."""
        flags &= DELIVERED_FLAGS
        delivered = (arbitration_id, flags, bytes(data), self.now_ns)
        for endpoint in self._endpoints:
            if endpoint is not sender:
                endpoint.rx.append(delivered)
        if not self.listeners:
            return
        timestamp = timestamp_of(self.now_ns)
        for listener in self.listeners:
            record = getattr(listener, "record_frame", None)
            if record is not None:
                record(timestamp, arbitration_id, flags, delivered[2], self.channel)
            else:
                listener(self._message(delivered))

    def _message(self, delivered: tuple[int, int, bytes, int]) -> can.Message:
        arbitration_id, flags, data, now_ns = delivered
        return stamped_message(now_ns, arbitration_id, flags, len(data), bytearray(data), self.channel)

    def close(self) -> None:
        for endpoint in self._endpoints:
            endpoint.shutdown()


class DirectEndpoint(can.BusABC):
    def __init__(self, name: str, channel: DirectChannel):
        self._channel = channel
        self.rx: deque[tuple[int, int, bytes, int]] = deque()
        self.channel_info = f"direct:{name}"
        super().__init__(channel=name)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._channel.deliver(self, msg.arbitration_id, frame_flags(msg), msg.data)

    def send_frame(self, arbitration_id: int, data: bytes, flags: int = 0) -> None:
        # a remote frame carries no data (as the can.Message of it has none)
        self._channel.deliver(self, arbitration_id, flags, b"" if flags & REMOTE else data)

    def _recv_internal(self, timeout: float | None):
        return (self._channel._message(self.rx.popleft()) if self.rx else None), False

    def drain(self) -> list[can.Message]:
        messages = [self._channel._message(delivered) for delivered in self.rx]
        self.rx.clear()
        return messages

    def drain_frames(self) -> list[Frame]:
        frames = [(arbitration_id, flags, data) for arbitration_id, flags, data, _ in self.rx]
        self.rx.clear()
        return frames
