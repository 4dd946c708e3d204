"""A compiled lockstep bus's delivery (end ns, id, flags, dlc, data) as the can.Message the Python model would have
delivered (the flags are buscontract.frames')."""
from __future__ import annotations

import can

from buscontract.frames import BRS, ESI, EXTENDED, FD, REMOTE
from harness.bus.vtime import timestamp_of

_new_message = object.__new__


def delivered_message(delivery: tuple, channel: int) -> can.Message:
    """A compiled bus's delivery (end ns, id, flags, dlc, data) as the message network.py would have delivered."""
    end_ns, arbitration_id, flags, dlc, data = delivery
    return stamped_message(end_ns, arbitration_id, flags, dlc, bytearray(data), channel)


def stamped_message(end_ns: int, arbitration_id: int, flags: int, dlc: int, data, channel: int) -> can.Message:
    """The one message every receiver of a frame shares, stamped with its end of transmission. Built slot by slot
    (a frame is already checked when sent; can.Message.__init__ would check it again)."""
    message = _new_message(can.Message)
    message.timestamp = timestamp_of(end_ns)
    message.arbitration_id = arbitration_id
    message.is_extended_id = bool(flags & EXTENDED)
    message.is_remote_frame = bool(flags & REMOTE)
    message.is_error_frame = False
    message.channel = channel
    message.dlc = dlc
    message.data = data
    message.is_fd = bool(flags & FD)
    message.is_rx = True
    message.bitrate_switch = bool(flags & BRS)
    message.error_state_indicator = bool(flags & ESI)
    return message
