"""Frames between python-can and the compiled lockstep bus (harness/kernel/bus.h): a message's kind as the bus's
flags, and a delivery (end ns, id, flags, dlc, data) as the message the Python model would have delivered."""
from __future__ import annotations

import can

from harness.bus.vtime import timestamp_of

_new_message = object.__new__

#: can.Message's frame kinds as the compiled bus's flags (harness/kernel/bus.h)
EXTENDED, REMOTE, FD, BRS, ESI = 1, 2, 4, 8, 16


def frame_flags(message: can.Message) -> int:
    return (EXTENDED * message.is_extended_id | REMOTE * message.is_remote_frame | FD * message.is_fd
            | BRS * message.bitrate_switch | ESI * message.error_state_indicator)


def delivered_message(delivery: tuple, channel: int) -> can.Message:
    """A compiled bus's delivery (end ns, id, flags, dlc, data) as the message network.py would have delivered."""
    end_ns, arbitration_id, flags, dlc, data = delivery
    message = _new_message(can.Message)
    message.timestamp = timestamp_of(end_ns)
    message.arbitration_id = arbitration_id
    message.is_extended_id = bool(flags & EXTENDED)
    message.is_remote_frame = bool(flags & REMOTE)
    message.is_error_frame = False
    message.channel = channel
    message.dlc = dlc
    message.data = bytearray(data)
    message.is_fd = bool(flags & FD)
    message.is_rx = True
    message.bitrate_switch = bool(flags & BRS)
    message.error_state_indicator = bool(flags & ESI)
    return message


# -- the frame-level API: frames as (arbitration_id, flags, data), no can.Message where the bus needs none --------

ERROR = 32     # an error frame (an external or real bus can deliver one; the lockstep bus gives nodes none)

Frame = tuple[int, int, bytes]


def codec_flags(codec) -> int:
    """The flags of a DBC message's frames (a buscontract MessageCodec: id format, FD, bit-rate switch)."""
    return EXTENDED * codec.is_extended_frame | FD * codec.is_fd | BRS * codec.bitrate_switch


def message_frame(message: can.Message) -> Frame:
    return (message.arbitration_id, frame_flags(message) | ERROR * message.is_error_frame, bytes(message.data))


def frame_message(arbitration_id: int, data: bytes, flags: int = 0) -> can.Message:
    """The can.Message of a frame, as MessageCodec.frame builds it."""
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=bool(flags & EXTENDED),
                       is_remote_frame=bool(flags & REMOTE), is_fd=bool(flags & FD),
                       bitrate_switch=bool(flags & BRS), error_state_indicator=bool(flags & ESI), check=False)


class FrameEndpoint:
    """The frame-level API over an endpoint's python-can `send` and its `drain`; the compiled lockstep bus's
    endpoint overrides both with calls that make no message at all."""

    def send_frame(self, arbitration_id: int, data: bytes, flags: int = 0) -> None:
        self.send(frame_message(arbitration_id, data, flags))

    def drain_frames(self) -> list[Frame]:
        return [message_frame(message) for message in self.drain()]


def frame_io(bus: can.BusABC):
    """(send_frame, drain_frames) of any bus: its own where it has them, else adapters over send and recv."""
    send_frame, drain_frames = getattr(bus, "send_frame", None), getattr(bus, "drain_frames", None)
    if send_frame is None:
        def send_frame(arbitration_id: int, data: bytes, flags: int = 0) -> None:
            bus.send(frame_message(arbitration_id, data, flags))
    if drain_frames is None:
        def drain_frames() -> list[Frame]:
            frames = []
            while (message := bus.recv(0.0)) is not None:
                frames.append(message_frame(message))
            return frames
    return send_frame, drain_frames
