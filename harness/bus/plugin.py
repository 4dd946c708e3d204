"""`riglockstep`: python-can's interface onto a live in-process lockstep bus, so
`can.Bus(interface="riglockstep", channel=NAME, node="dut")` attaches a node to the LockstepNetwork registered as NAME
(harness.bus.registry). Attach from the thread that advances the network; the bus behaves as `network.attach`'s."""
from __future__ import annotations

import can

from harness.bus import registry
from harness.bus.lockstep import LockstepBus


class RigLockstepBus(LockstepBus):
    """A node on the named network. `node` is its name there (default: the first free `nodeN`); `bitrate` and
    `data_bitrate`, if given, must be the network's (the network owns the timing)."""

    def __init__(self, channel: str, node: str | None = None, receive_own_messages: bool = False,
                 bitrate: int | None = None, data_bitrate: int | None = None, **kwargs) -> None:
        try:
            network = registry.lookup(str(channel))
        except LookupError as error:
            raise can.CanInitializationError(f"riglockstep: {error}") from None
        timing = network.timing
        for key, given, actual in (("bitrate", bitrate, timing.bitrate), ("data_bitrate", data_bitrate,
                                                                           timing.data_bitrate)):
            if given is not None and int(given) != actual:
                raise can.CanInitializationError(f"riglockstep: network {channel!r} runs at {key}={actual}, "
                                                 f"not {given}")
        name = node or network.free_node_name()
        try:
            network.add_node(name, receive_own_messages)
        except ValueError as error:
            raise can.CanInitializationError(f"riglockstep: network {channel!r}: {error}") from None
        super().__init__(channel=name, network=network, **kwargs)
        network.add_endpoint(self)
        self.network_name = str(channel)
        self.channel_info = f"riglockstep:{channel}/{name}"
