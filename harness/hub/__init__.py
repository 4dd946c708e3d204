"""The rig's cross-process CAN hub on 127.0.0.1: one broadcast domain per channel name for socketcand (TCP) clients,
classic CAN and (for clients that ask) CAN FD, an optional SLCAN adapter on the default channel, with hooks for bus
faults (`frame_filter`) and recording (`listeners`). See docs/hub.md."""
from harness.hub.address import resolve_loopback
from harness.hub.cli import add_arguments, main_hub
from harness.hub.core import DEFAULT_CHANNEL, DEFAULT_PORT, FrameFilter, Hub

__all__ = ["DEFAULT_CHANNEL", "DEFAULT_PORT", "FrameFilter", "Hub", "add_arguments", "main_hub", "resolve_loopback"]
