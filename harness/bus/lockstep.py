"""`lockstep` bus endpoint: a python-can BusABC on the rig's in-process LockstepNetwork. Sending queues a frame at
the network's virtual time; receiving never waits (time moves only when the runner advances the network)."""
from __future__ import annotations

from typing import TYPE_CHECKING

import can
from can import BusState

from buscontract.frames import Frame, FrameEndpoint, message_frame
from harness.bus.confinement import ErrorState
from harness.bus.deliveries import delivered_message

if TYPE_CHECKING:
    from harness.bus.network import LockstepNetwork

_STATES = {ErrorState.ACTIVE: BusState.ACTIVE, ErrorState.PASSIVE: BusState.PASSIVE, ErrorState.BUS_OFF: BusState.ERROR}


class LockstepBus(FrameEndpoint, can.BusABC):
    """One node's view of a LockstepNetwork. Received messages are shared with other receivers: do not mutate."""

    def __init__(self, channel: str, network: "LockstepNetwork", **kwargs):
        self._network = network
        self._node = network.nodes[channel]
        self.channel_info = f"lockstep:{channel}"
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self._network.submit(self._node.name, msg):
            raise self._network.queue_full(self._node.name, msg.arbitration_id)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        core = self._network._core
        if core is not None:
            delivery = core.pop(self._node.index)
            return (None if delivery is None else delivered_message(delivery, self._network.channel)), False
        rx = self._node.rx
        return (rx.popleft() if rx else None), False

    def drain(self) -> list[can.Message]:
        """Every message delivered so far, oldest first (no filtering; the fast path for rig nodes)."""
        core = self._network._core
        if core is not None:
            channel = self._network.channel
            return [delivered_message(delivery, channel) for delivery in core.drain(self._node.index)]
        rx = self._node.rx
        messages = list(rx)
        rx.clear()
        return messages

    def send_frame(self, arbitration_id: int, data: bytes, flags: int = 0) -> None:
        """Queue one frame (buscontract.frames): on the compiled bus no can.Message is made."""
        if not self._network.submit_frame(self._node.name, arbitration_id, flags, data):
            raise self._network.queue_full(self._node.name, arbitration_id)

    def drain_frames(self) -> list[Frame]:
        """Every frame delivered so far as (arbitration_id, flags, data), oldest first."""
        core = self._network._core
        if core is not None:
            return core.drain_frames(self._node.index)
        return [message_frame(message) for message in self.drain()]

    @property
    def state(self) -> BusState:
        return _STATES[self._network.error_state(self._node.name)]

    @property
    def error_counters(self) -> tuple[int, int]:
        """(TEC, REC) of this node."""
        counters = self._node.counters
        return counters.tec, counters.rec

    def shutdown(self) -> None:
        if not self._is_shutdown:
            self._network.detach(self._node.name)
        super().shutdown()
