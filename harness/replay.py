"""A real-time run replayed in lockstep: the frames the rig sent (sensor frames, goals, SYNC), read back from its CAN
log, are fed step by step — each SYNC closes a step, as on the wire — to the plan's DUT node built afresh in this
process, and what it decides (its commands, its contact events) is set beside what it decided in real time (the
DUT's frames in the same log). Where they differ is where wall-clock timing changed the DUT's decisions."""
from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import can

from buscontract.codec import codecs_for
from buscontract.contract import load_database
from buscontract.events import EventAssembler
from buscontract.frames import FrameEndpoint
from buscontract.sync import SyncConvention
from harness.bus.recorder import read_log
from harness.bus.vtime import virtual_ns_of

MAIN_CHANNEL = 1
TIME_MATCH_S = 0.0015        # two detections of one detector within 1.5 ms are one decision (a step and a half)
RIG_SENDERS = {"Rig", "Plant", "Operator"}


class ReplayError(ValueError):
    """A run folder that cannot be replayed; the message names the file and why."""


class _ReplayBus(FrameEndpoint, can.BusABC):
    """The DUT's bus in a replay: the replay puts each step's frames in `rx`; what the node sends is kept in `sent`."""

    def __init__(self) -> None:
        self.rx: deque[can.Message] = deque()
        self.sent: list[can.Message] = []
        self.channel_info = "replay"
        super().__init__(channel="replay")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        return (self.rx.popleft() if self.rx else None), False

    def drain(self) -> list[can.Message]:
        messages = list(self.rx)
        self.rx.clear()
        return messages


@dataclass
class Decisions:
    """A DUT's decisions over a run: its contact events, and its command payload per answered SYNC time."""

    events: list[tuple[str, float, float]] = field(default_factory=list)     # (detector, time [s], magnitude)
    commands: dict[int, bytes] = field(default_factory=dict)                 # SYNC time [ns] -> command payload


@dataclass
class ReplayComparison:
    steps: int
    realtime_events: int
    lockstep_events: int
    only_realtime: list[dict[str, Any]]
    only_lockstep: list[dict[str, Any]]
    command_steps: int                     # steps with a command in both
    command_steps_differing: int
    first_differing_command_s: float | None

    @property
    def differences(self) -> int:
        return len(self.only_realtime) + len(self.only_lockstep) + self.command_steps_differing

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "differences": self.differences}

    def measurements(self) -> dict[str, float]:
        return {"replay.event_differences": float(len(self.only_realtime) + len(self.only_lockstep)),
                "replay.command_steps_differing": float(self.command_steps_differing)}


def _rig_ids(contract: str) -> frozenset[int]:
    """Ids of the frames the rig's side sends (the DBC's transmitters), which a replay feeds the DUT."""
    return frozenset(m.frame_id for m in load_database(contract).messages if set(m.senders) & RIG_SENDERS)


def _arbitration(message: can.Message) -> tuple[int, int]:
    return (message.arbitration_id >> 18, 1) if message.is_extended_id else (message.arbitration_id, 0)


def logged_decisions(messages: list[can.Message], contract: str, command_ids: frozenset[int]) -> Decisions:
    """What the DUT decided in the logged run: its events (their own times) and, per SYNC its heartbeat answered,
    the first command it sent for it."""
    convention = SyncConvention.for_robot(contract)
    assembler, decisions = EventAssembler(contract), Decisions()
    sync_times: dict[int, int] = {}
    first: bytes | None = None
    for message in messages:
        frame_id, data = message.arbitration_id, bytes(message.data)
        if frame_id == convention.sync.frame_id:
            sync = convention.decode_sync(data)
            sync_times[sync.counter] = sync.time_ns
        elif frame_id in command_ids:
            first = data if first is None else first
        elif frame_id == convention.heartbeat.frame_id:
            heartbeat = convention.decode_heartbeat(data)
            if heartbeat.ready and first is not None and heartbeat.sync_counter in sync_times:
                decisions.commands.setdefault(sync_times[heartbeat.sync_counter], first)
            first = None
        else:
            assembler.feed(frame_id, data)
    decisions.events = [(e.detector, e.time_ns / 1e9, e.magnitude) for e in assembler.events]
    return decisions


def rig_steps(messages: list[can.Message], contract: str, phase_ns: int):
    """The rig's logged frames as the DUT's steps: (the step's SYNC, the frames the DUT drains in it). A log of an
    external bus is in send order, where SYNC closes each step. The lockstep bus's log is in wire order, stamped in
    virtual time as each frame ends (SYNC first in its step): there a step's DUT drains what ended by its SYNC time
    plus the DUT's phase, in wire order, as an in-process DUT does (a long burst's last frames reach it a step
    later, after the SYNC before them). A DUT process gets a step's frames sorted by arbitration (SyncStepper)."""
    sync_id = SyncConvention.for_robot(contract).sync.frame_id
    rig = [m for m in messages if m.arbitration_id in _rig_ids(contract)]
    if rig and rig[0].arbitration_id <= sync_id:       # the lockstep wire: SYNC (or an e-stop) leads each step
        yield from _by_drain_time(rig, contract, phase_ns)
        return
    step: list[can.Message] = []
    for message in rig:
        step.append(message)
        if message.arbitration_id == sync_id:       # a DUT process gets them in arbitration order (SyncStepper)
            yield message, sorted(step, key=_arbitration)
            step = []


def _by_drain_time(rig: list[can.Message], contract: str, phase_ns: int):
    convention = SyncConvention.for_robot(contract)
    syncs = [m for m in rig if m.arbitration_id == convention.sync.frame_id]
    frames = iter(rig)
    pending = next(frames, None)
    for sync_message in syncs:
        drain_ns = convention.decode_sync(bytes(sync_message.data)).time_ns + phase_ns
        step = []
        while pending is not None and virtual_ns_of(pending.timestamp) <= drain_ns:
            step.append(pending)
            pending = next(frames, None)
        yield sync_message, step


def replayed_decisions(messages: list[can.Message], contract: str, command_ids: frozenset[int], node,
                       bus: _ReplayBus, phase_ns: int) -> tuple[Decisions, int]:
    """Feed the rig's logged frames to `node` (built on `bus`) one step at a time, in the order its DUT got them,
    stepping it at the step's SYNC time plus `phase_ns`; what it decides, and the steps replayed."""
    convention = SyncConvention.for_robot(contract)
    assembler, decisions, steps = EventAssembler(contract), Decisions(), 0
    for sync_message, frames in rig_steps(messages, contract, phase_ns):
        sync = convention.decode_sync(bytes(sync_message.data))
        bus.rx.extend(frames)
        bus.sent.clear()
        node.step(sync.time_ns + phase_ns)
        steps += 1
        commands = [bytes(m.data) for m in bus.sent if m.arbitration_id in command_ids]
        if commands:
            decisions.commands[sync.time_ns] = commands[0]
        for sent in bus.sent:
            assembler.feed(sent.arbitration_id, bytes(sent.data))
    decisions.events = [(e.detector, e.time_ns / 1e9, e.magnitude) for e in assembler.events]
    return decisions, steps


def compare(realtime: Decisions, lockstep: Decisions, steps: int) -> ReplayComparison:
    def unmatched(ours, theirs):
        out = []
        for detector, t, magnitude in ours:
            if not any(d == detector and abs(u - t) <= TIME_MATCH_S for d, u, _ in theirs):
                out.append({"detector": detector, "t": t, "magnitude": magnitude})
        return out

    both = sorted(set(realtime.commands) & set(lockstep.commands))
    differing = [t for t in both if realtime.commands[t] != lockstep.commands[t]]
    return ReplayComparison(steps, len(realtime.events), len(lockstep.events),
                            unmatched(realtime.events, lockstep.events), unmatched(lockstep.events, realtime.events),
                            len(both), len(differing), differing[0] / 1e9 if differing else None)


def replay_run(folder: Path, loaded, phase_ns: int) -> ReplayComparison:
    """Replay the run in `folder` (its CAN log) against the plan's DUT node, built in this process from the plan's
    preset and config, and compare its decisions."""
    from harness.dut_loader import load_dut_class

    log = next((folder / name for name in ("can.blf", "can.log", "can.asc") if (folder / name).is_file()), None)
    if log is None:
        raise ReplayError(f"{folder}: no CAN log (can.blf, can.log or can.asc) to replay")
    node_path = loaded.plan.dut.node if loaded.plan.dut.node not in ("none", "external") else loaded.robot.dut
    if not node_path:
        raise ReplayError(f"{folder}: the plan names no DUT node to replay against")
    contract = loaded.robot.contract
    messages = [m for m in read_log(log) if not m.is_error_frame and m.channel in (None, 0, MAIN_CHANNEL)]
    mapping = loaded.robot.signal_mapping()
    codecs = codecs_for(contract)
    command_ids = frozenset(codecs[m.message].frame_id for m in mapping.actuators)
    bus = _ReplayBus()
    node = load_dut_class(node_path)(bus, None, loaded.plan.dut.preset,
                                     loaded.robot.node_config(node_path, loaded.plan.dut.config))
    try:
        replayed, steps = replayed_decisions(messages, contract, command_ids, node, bus, phase_ns)
    finally:
        bus.shutdown()
    return compare(logged_decisions(messages, contract, command_ids), replayed, steps)


def write_replay(path: Path, comparison: ReplayComparison) -> Path:
    """The comparison as JSON at `path` (a run folder: its replay.json)."""
    path = path / "replay.json" if path.is_dir() else path
    path.write_text(json.dumps(_finite(comparison.as_dict()), indent=2) + "\n")
    return path


def _finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def add_arguments(parser) -> None:
    parser.add_argument("run", metavar="RUN_DIR", help="a run's folder (harness run --out DIR writes DIR/<plan>/)")
    parser.add_argument("--out", metavar="FILE", help="the comparison as JSON (default RUN_DIR/replay.json)")


def main(args) -> int:
    """`harness replay RUN_DIR`: exit 0 the DUT decided the same, 1 it decided otherwise, 2 bad input."""
    import sys

    from harness.sweep import SweepError, load_run

    try:
        run = load_run(args.run)
        comparison = replay_run(run.folder, run.loaded, round(run.loaded.plan.plan.dut_phase * 1e9))
    except (SweepError, ReplayError) as error:
        print(f"harness replay: {error}", file=sys.stderr)
        return 2
    out = write_replay(Path(args.out) if args.out else run.folder, comparison)
    print(f"{run.loaded.plan.plan.name}: {comparison.steps} steps replayed in lockstep: "
          f"{len(comparison.only_realtime)} event(s) only in the run, {len(comparison.only_lockstep)} only in the "
          f"replay, {comparison.command_steps_differing} of {comparison.command_steps} commands differ; {out}")
    return 1 if comparison.differences else 0
