"""The frame-level bus API shared by the rig and the DUTs: a frame as (arbitration_id, flags, data), with
`send_frame` and `drain_frames` on the rig's buses (its compiled lockstep bus makes no can.Message for them), and
adapters over python-can's send and recv for every other bus (external DUTs, real interfaces, tools)."""
from __future__ import annotations

import can

from buscontract.sync import receive_all

#: can.Message's frame kinds as the compiled bus's flags (harness/kernel/bus.h)
EXTENDED, REMOTE, FD, BRS, ESI = 1, 2, 4, 8, 16


def frame_flags(message: can.Message) -> int:
    return (EXTENDED * message.is_extended_id | REMOTE * message.is_remote_frame | FD * message.is_fd
            | BRS * message.bitrate_switch | ESI * message.error_state_indicator)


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
    """(send_frame, drain_frames) of any bus: its own where it has them, else adapters over python-can's send and
    the bus's drain() (or recv until it has nothing more), as buscontract.sync.receive_all reads a bus."""
    send_frame, drain_frames = getattr(bus, "send_frame", None), getattr(bus, "drain_frames", None)
    if send_frame is None:
        def send_frame(arbitration_id: int, data: bytes, flags: int = 0) -> None:
            bus.send(frame_message(arbitration_id, data, flags))
    if drain_frames is None:
        def drain_frames() -> list[Frame]:
            return [message_frame(message) for message in receive_all(bus)]
    return send_frame, drain_frames
