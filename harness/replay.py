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
from buscontract.sync import SyncConvention
from harness.bus.recorder import read_log
from harness.bus.vtime import virtual_ns_of
from harness.json_values import json_safe as _finite
from harness.rigbus import QueuedEndpoint

MAIN_CHANNEL = 1
TIME_MATCH_S = 0.0015        # two detections of one detector within 1.5 ms are one decision (a step and a half)
RIG_SENDERS = {"Rig", "Plant", "Operator"}


class ReplayError(ValueError):
    """A run folder that cannot be replayed; the message names the file and why."""


class _ReplayBus(QueuedEndpoint):
    """The DUT's bus in a replay: the replay puts each step's frames in `rx`; what the node sends is kept in `sent`."""

    def __init__(self) -> None:
        self.sent: list[can.Message] = []
        super().__init__("replay", "replay")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)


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


def logged_decisions(messages: list[can.Message], contract: str, command_ids: frozenset[int], order: str,
                     phase_ns: int) -> Decisions:
    """What the DUT decided in the logged run: its events (their own times) and its first command of each step,
    keyed by the step's SYNC time. On the lockstep wire ("wire") a command belongs to the step whose DUT phase it
    follows (stamps are virtual); in send order ("send") to the SYNC the next heartbeat echoes, the earliest
    unanswered one with that counter (a DUT process answers its SYNCs in order)."""
    convention = SyncConvention.for_robot(contract)
    assembler, decisions = EventAssembler(contract), Decisions()
    unanswered: deque[tuple[int, int]] = deque()          # (counter, SYNC time), oldest first
    sync_starts: list[int] = []
    first: bytes | None = None
    for message in messages:
        frame_id, data = message.arbitration_id, bytes(message.data)
        if frame_id == convention.sync.frame_id:
            sync = convention.decode_sync(data)
            unanswered.append((sync.counter, sync.time_ns))
            sync_starts.append(sync.time_ns)
        elif frame_id in command_ids:
            if order == "wire":
                sent_ns = virtual_ns_of(message.timestamp) - phase_ns
                step = next((t for t in reversed(sync_starts) if t < sent_ns), None)
                if step is not None:
                    decisions.commands.setdefault(step, data)
            elif first is None:
                first = data
        elif frame_id == convention.heartbeat.frame_id:
            heartbeat = convention.decode_heartbeat(data)
            answered = _answered(unanswered, heartbeat.sync_counter) if heartbeat.ready else None
            if order == "send" and answered is not None and first is not None:
                decisions.commands.setdefault(answered, first)
            first = None
        else:
            assembler.feed(frame_id, data)
    decisions.events = [(e.detector, e.time_ns / 1e9, e.magnitude) for e in assembler.events]
    return decisions


def _answered(unanswered: deque, counter: int) -> int | None:
    """The SYNC time a heartbeat echoing `counter` answers; the SYNCs before it went unanswered."""
    while unanswered:
        sent_counter, time_ns = unanswered.popleft()
        if sent_counter == counter:
            return time_ns
    return None


def log_order(folder: Path, rig: list[can.Message], sync_id: int) -> str:
    """"wire" for a log of the lockstep bus (frames in wire order, stamped in virtual time), "send" for an external
    bus's (the rig's frames in send order): as the run's result.json says, else guessed from the first frame."""
    try:
        order = json.loads((folder / "result.json").read_text()).get("timing", {}).get("log_order")
    except (OSError, ValueError, AttributeError):
        order = None
    if order in ("wire", "send"):
        return order
    return "wire" if rig and rig[0].arbitration_id <= sync_id else "send"


def rig_steps(messages: list[can.Message], contract: str, order: str, step_ns: int, steps: int, phase_ns: int):
    """The rig's logged frames as the DUT's steps: (the step's time, the frames the DUT drains in it). In send order
    (an external bus) each SYNC closes a step, and a DUT process gets its frames sorted by arbitration
    (SyncStepper). On the lockstep wire the in-process DUT steps every h at t_n + phase and drains, in wire order,
    what ended by then (a long burst's last frames reach it a step later, after the SYNC before them)."""
    convention = SyncConvention.for_robot(contract)
    rig = [m for m in messages if m.arbitration_id in _rig_ids(contract)]
    if order == "wire":
        frames = iter(rig)
        pending = next(frames, None)
        for n in range(steps):
            drain_ns, step = n * step_ns + phase_ns, []
            while pending is not None and virtual_ns_of(pending.timestamp) <= drain_ns:
                step.append(pending)
                pending = next(frames, None)
            yield n * step_ns, step
        return
    step = []
    for message in rig:
        step.append(message)
        if message.arbitration_id == convention.sync.frame_id:   # SYNC closes the step
            yield convention.decode_sync(bytes(message.data)).time_ns, sorted(step, key=_arbitration)
            step = []


def replayed_decisions(steps, contract: str, command_ids: frozenset[int], node, bus: _ReplayBus,
                       phase_ns: int) -> tuple[Decisions, int]:
    """Feed each step's frames to `node` (built on `bus`) and step it at the step's time plus `phase_ns`; what it
    decides, and the steps replayed."""
    assembler, decisions, count = EventAssembler(contract), Decisions(), 0
    for t_ns, frames in steps:
        bus.rx.extend(frames)
        bus.sent.clear()
        node.step(t_ns + phase_ns)
        count += 1
        commands = [bytes(m.data) for m in bus.sent if m.arbitration_id in command_ids]
        if commands:
            decisions.commands[t_ns] = commands[0]
        for sent in bus.sent:
            assembler.feed(sent.arbitration_id, bytes(sent.data))
    decisions.events = [(e.detector, e.time_ns / 1e9, e.magnitude) for e in assembler.events]
    return decisions, count


def compare(realtime: Decisions, lockstep: Decisions, steps: int, last_ns: int) -> ReplayComparison:
    """Events matched one to one (one detector, within TIME_MATCH_S, the same magnitude); commands step by step, a
    step with a command on one side only differing too (but the run's last, whose command a log may lack)."""
    def unmatched(ours, theirs):
        left, out = list(theirs), []
        for detector, t, magnitude in ours:
            match = next((k for k, (d, u, m) in enumerate(left) if d == detector and abs(u - t) <= TIME_MATCH_S
                          and math.isclose(m, magnitude, rel_tol=1e-6, abs_tol=1e-9)), None)
            if match is None:
                out.append({"detector": detector, "t": t, "magnitude": magnitude})
            else:
                del left[match]
        return out

    compared = sorted((set(realtime.commands) | set(lockstep.commands)) - {last_ns})
    differing = [t for t in compared if realtime.commands.get(t) != lockstep.commands.get(t)]
    return ReplayComparison(steps, len(realtime.events), len(lockstep.events),
                            unmatched(realtime.events, lockstep.events), unmatched(lockstep.events, realtime.events),
                            len(compared), len(differing), differing[0] / 1e9 if differing else None)


def replay_run(folder: Path, loaded) -> ReplayComparison:
    """Replay the run in `folder` (its CAN log) against the plan's DUT node — the robot's production node for an
    external DUT, which stands in for it — built in this process from the plan's preset and config, and compare
    its decisions with those in the log."""
    from harness.dut_loader import DutLoadError, load_dut_class

    log = next((folder / name for name in ("can.blf", "can.log", "can.asc") if (folder / name).is_file()), None)
    if log is None:
        raise ReplayError(f"{folder}: no CAN log (can.blf, can.log or can.asc) to replay")
    if loaded.plan.dut.node == "none" and not _external(folder):
        raise ReplayError(f"{folder}: the run had no DUT: there are no decisions to replay")
    node_path = loaded.plan.dut.node if loaded.plan.dut.node not in ("none", "external") else loaded.robot.dut
    if not node_path:
        raise ReplayError(f"{folder}: the plan names no DUT node to replay against")
    contract = loaded.robot.contract
    try:
        messages = [m for m in read_log(log) if not m.is_error_frame and m.channel in (None, 0, MAIN_CHANNEL)]
    except (OSError, ValueError) as error:
        raise ReplayError(f"{log}: cannot read the CAN log ({error})") from None
    command_ids = frozenset(codecs_for(contract)[m.message].frame_id for m in loaded.robot.signal_mapping().actuators)
    sync_id = SyncConvention.for_robot(contract).sync.frame_id
    order = log_order(folder, [m for m in messages if m.arbitration_id in _rig_ids(contract)], sync_id)
    step_ns, phase_ns = round(loaded.plan.plan.step * 1e9), round(loaded.plan.plan.dut_phase * 1e9)
    bus = _ReplayBus()
    try:
        node = load_dut_class(node_path)(bus, None, loaded.plan.dut.preset,
                                         loaded.robot.node_config(node_path, loaded.plan.dut.config))
        steps = rig_steps(messages, contract, order, step_ns, round(loaded.plan.plan.duration * 1e9 / step_ns),
                          phase_ns)
        replayed, count = replayed_decisions(steps, contract, command_ids, node, bus, phase_ns)
    except DutLoadError as error:
        raise ReplayError(str(error)) from None
    finally:
        bus.shutdown()
    logged = logged_decisions(messages, contract, command_ids, order, phase_ns)
    return compare(logged, replayed, count, max([*logged.commands, *replayed.commands], default=0))


def _external(folder: Path) -> bool:
    try:
        return json.loads((folder / "result.json").read_text()).get("dut", {}).get("node") == "external"
    except (OSError, ValueError, AttributeError):
        return False


def write_replay(path: Path, comparison: ReplayComparison) -> Path:
    """The comparison as JSON at `path` (a run folder: its replay.json)."""
    path = path / "replay.json" if path.is_dir() else path
    path.write_text(json.dumps(_finite(comparison.as_dict()), indent=2) + "\n")
    return path


def add_arguments(parser) -> None:
    parser.add_argument("run", metavar="RUN_DIR", help="a run's folder (harness run --out DIR writes DIR/<plan>/)")
    parser.add_argument("--out", metavar="FILE", help="the comparison as JSON (default RUN_DIR/replay.json)")


def main(args) -> int:
    """`harness replay RUN_DIR`: exit 0 the DUT decided the same, 1 it decided otherwise, 2 bad input."""
    import sys

    from harness.sweep import SweepError, load_run

    try:
        run = load_run(args.run)
        comparison = replay_run(run.folder, run.loaded)
    except (SweepError, ReplayError) as error:
        print(f"harness replay: {error}", file=sys.stderr)
        return 2
    out = write_replay(Path(args.out) if args.out else run.folder, comparison)
    print(f"{run.loaded.plan.plan.name}: {comparison.steps} steps replayed in lockstep: "
          f"{len(comparison.only_realtime)} event(s) only in the run, {len(comparison.only_lockstep)} only in the "
          f"replay, {comparison.command_steps_differing} of {comparison.command_steps} commands differ; {out}")
    return 1 if comparison.differences else 0
