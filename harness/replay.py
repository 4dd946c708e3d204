"""A real-time run replayed in lockstep: the frames the rig sent (sensor frames, goals, SYNC), read back from its CAN
log, are fed step by step — each SYNC closes a step, as on the wire — to a DUT, and what it decides (its commands,
its contact events) is set beside what it decided in real time (the DUT's frames in the same log). The DUT is the
plan's node built afresh in this process, or, with a bus, the DUT on that bus itself (a controller in its own
process or on a real interface), driven in lockstep: each step's frames, then SYNC, then a wait for its echo.
Where they differ is where wall-clock timing changed the DUT's decisions."""
from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import asdict, dataclass, field, replace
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
from harness.rigbus import BusLost, DutError, DutRefused, DutTimeout, ExternalRig, QueuedEndpoint

MAIN_CHANNEL = 1
TIME_MATCH_S = 0.0015        # two detections of one detector within 1.5 ms are one decision (a step and a half)
RIG_SENDERS = {"Rig", "Plant", "Operator"}


class ReplayError(ValueError):
    """A run folder that cannot be replayed; the message names the file and why."""


class ReplayAborted(RuntimeError):
    """The replay over a bus could not finish: no DUT joined (`joined` False), it stopped answering, a second one
    answered, or the bus went away (the message says after how many steps)."""

    def __init__(self, message: str, joined: bool):
        super().__init__(message)
        self.joined = joined


class _ReplayBus(QueuedEndpoint):
    """The DUT's bus in a replay: the replay puts each step's frames in `rx`; what the node sends is kept in `sent`."""

    def __init__(self) -> None:
        self.sent: list[can.Message] = []
        super().__init__("replay", "replay")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)


@dataclass
class Decisions:
    """A DUT's decisions over a run: its contact events, its command payload per answered SYNC time, and the SYNC
    times it answered (a DUT on a bus may answer a SYNC without a command, or, late, not within the run)."""

    events: list[tuple[str, float, float]] = field(default_factory=list)     # (detector, time [s], magnitude)
    commands: dict[int, bytes] = field(default_factory=dict)                 # SYNC time [ns] -> command payload
    answered: set[int] | None = field(default_factory=set)     # SYNC times [ns] answered; None: every step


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
    unanswered_in_run: int = 0             # SYNCs the run's DUT did not answer within the run (late or skipped:
    unanswered_in_replay: int = 0          # timing, not decisions); SYNCs answered in the run, not in the replay
    against: str = ""                      # the DUT replayed against: a node in process, or the bus and its Version
    dut_version: str | None = None         # over a bus: the Version the replayed DUT joined with
    run_dut_version: str | None = None     # the Version the run's DUT joined with (result.json), if it had one

    @property
    def same_dut(self) -> bool | None:
        """Over a bus: whether the DUT that answered the replay announced the run's DUT's Version."""
        if self.dut_version is None or self.run_dut_version is None:
            return None
        return self.dut_version == self.run_dut_version

    @property
    def differences(self) -> int:
        return len(self.only_realtime) + len(self.only_lockstep) + self.command_steps_differing

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "differences": self.differences, "same_dut": self.same_dut}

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
            if order == "send" and answered is not None:
                decisions.answered.add(answered)
                if first is not None:
                    decisions.commands.setdefault(answered, first)
            first = None
        else:
            assembler.feed(frame_id, data)
    decisions.events = [(e.detector, e.time_ns / 1e9, e.magnitude) for e in assembler.events]
    if order == "wire":
        decisions.answered = None                 # in process the DUT steps every step, a SYNC lost or not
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
        decisions.answered.add(t_ns)
        count += 1
        commands = [bytes(m.data) for m in bus.sent if m.arbitration_id in command_ids]
        if commands:
            decisions.commands[t_ns] = commands[0]
        for sent in bus.sent:
            assembler.feed(sent.arbitration_id, bytes(sent.data))
    decisions.events = [(e.detector, e.time_ns / 1e9, e.magnitude) for e in assembler.events]
    return decisions, count


def compare(realtime: Decisions, lockstep: Decisions, steps: int, last_ns: int) -> ReplayComparison:
    """Events matched one to one (one detector, within TIME_MATCH_S, the same magnitude); commands step by step over
    the steps both answered, a step with a command on one side only differing too (but the run's last, whose
    command a log may lack). A SYNC answered on one side only is counted apart: the run's DUT answered it too late
    for the run or skipped it (its timing, which the run's measurements judge), or the replay's DUT did not."""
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

    steps_seen = {*realtime.commands, *lockstep.commands, *(realtime.answered or ()), *(lockstep.answered or ())}
    in_run = steps_seen if realtime.answered is None else realtime.answered
    in_replay = steps_seen if lockstep.answered is None else lockstep.answered
    both = in_run & in_replay
    compared = sorted(((set(realtime.commands) | set(lockstep.commands)) & both) - {last_ns})
    differing = [t for t in compared if realtime.commands.get(t) != lockstep.commands.get(t)]
    return ReplayComparison(steps, len(realtime.events), len(lockstep.events),
                            unmatched(realtime.events, lockstep.events), unmatched(lockstep.events, realtime.events),
                            len(compared), len(differing), differing[0] / 1e9 if differing else None,
                            len(in_replay - in_run - {last_ns}), len(in_run - in_replay - {last_ns}))


@dataclass
class _RunLog:
    """What a replay needs of a run: the frames of its main bus, the contract, the DUT's command ids, the log's
    order and the plan's step and DUT phase [ns]."""

    folder: Path
    messages: list[can.Message]
    contract: str
    command_ids: frozenset[int]
    order: str
    step_ns: int
    phase_ns: int
    steps: int

    def rig_steps(self):
        return rig_steps(self.messages, self.contract, self.order, self.step_ns, self.steps, self.phase_ns)

    def logged(self) -> Decisions:
        return logged_decisions(self.messages, self.contract, self.command_ids, self.order, self.phase_ns)


def _read_run(folder: Path, loaded) -> _RunLog:
    log = next((folder / name for name in ("can.blf", "can.log", "can.asc") if (folder / name).is_file()), None)
    if log is None:
        raise ReplayError(f"{folder}: no CAN log (can.blf, can.log or can.asc) to replay")
    if loaded.plan.dut.node == "none" and not _run_dut(folder).get("node") == "external":
        raise ReplayError(f"{folder}: the run had no DUT: there are no decisions to replay")
    contract = loaded.robot.contract
    try:
        messages = [m for m in read_log(log) if not m.is_error_frame and m.channel in (None, 0, MAIN_CHANNEL)]
    except (OSError, ValueError) as error:
        raise ReplayError(f"{log}: cannot read the CAN log ({error})") from None
    command_ids = frozenset(codecs_for(contract)[m.message].frame_id for m in loaded.robot.signal_mapping().actuators)
    sync_id = SyncConvention.for_robot(contract).sync.frame_id
    order = log_order(folder, [m for m in messages if m.arbitration_id in _rig_ids(contract)], sync_id)
    step_ns, phase_ns = round(loaded.plan.plan.step * 1e9), round(loaded.plan.plan.dut_phase * 1e9)
    return _RunLog(folder, messages, contract, command_ids, order, step_ns, phase_ns,
                   round(loaded.plan.plan.duration * 1e9 / step_ns))


def _compared(run: _RunLog, replayed: Decisions, count: int, **about) -> ReplayComparison:
    logged, dut = run.logged(), _run_dut(run.folder)
    comparison = compare(logged, replayed, count, max([*logged.commands, *replayed.commands], default=0))
    announced = dut.get("version") if dut.get("node") == "external" else None    # a Version frame's software text
    return replace(comparison, run_dut_version=announced, **about)


def replay_run(folder: Path, loaded) -> ReplayComparison:
    """Replay the run in `folder` (its CAN log) against the plan's DUT node — the robot's production node for an
    external DUT, which stands in for it — built in this process from the plan's preset and config, and compare
    its decisions with those in the log."""
    from harness.dut_loader import DutLoadError, load_dut_class

    run = _read_run(folder, loaded)
    node_path = loaded.plan.dut.node if loaded.plan.dut.node not in ("none", "external") else loaded.robot.dut
    if not node_path:
        raise ReplayError(f"{folder}: the plan names no DUT node to replay against")
    bus = _ReplayBus()
    try:
        node = load_dut_class(node_path)(bus, None, loaded.plan.dut.preset,
                                         loaded.robot.node_config(node_path, loaded.plan.dut.config))
        replayed, count = replayed_decisions(run.rig_steps(), run.contract, run.command_ids, node, bus,
                                             run.phase_ns)
    except DutLoadError as error:
        raise ReplayError(str(error)) from None
    finally:
        bus.shutdown()
    stand_in = " (standing in for the run's external DUT)" if loaded.plan.dut.node in ("none", "external") else ""
    return _compared(run, replayed, count, against=f"{node_path} in process{stand_in}")


def replay_on_bus(folder: Path, loaded, spec: str, timeout: float) -> ReplayComparison:
    """Replay the run in `folder` against the DUT on the bus `spec` (a DUT process on the hub, or a controller on
    a real interface), in lockstep: the DUT joins as for a run (its Version), then each step's logged rig frames go
    out, SYNC last, and each SYNC waits for the DUT's heartbeat echoing it (`timeout` seconds, for the join too).
    What the DUT sends is read as a run's log is, and compared with the run's."""
    from buscontract.busspec import BusOpenError
    from harness.dut_command import dut_bus, dut_command
    from harness.runner import external_bus_spec

    run = _read_run(folder, loaded)
    if run.order != "send":
        raise ReplayError(f"{folder}: the run's DUT was in the rig's process (its log is the lockstep bus's, in "
                          f"wire order): a DUT on a bus would step on the same frames in another order; replay it "
                          f"without --bus, or run the plan against the DUT on the bus (--dut external)")
    wire: list[can.Message] = []                    # the replay's own bus, in send order, as a run's log is
    try:
        spec = external_bus_spec(spec, loaded.robot.bus)      # an FD robot's DUT is on the bus as FD
        rig = ExternalRig(spec, run.contract, [lambda m: m.is_error_frame or wire.append(m)], timeout,
                          dut_command=dut_command(loaded, spec))
    except (BusOpenError, ValueError) as error:       # their messages name the spec
        raise ReplayError(str(error)) from None
    driver = _LockstepDriver(rig, SyncConvention.for_robot(run.contract).sync.frame_id)
    try:
        version = rig.join()
        driver.drive(run.rig_steps())
    except DutRefused as error:
        raise ReplayError(str(error)) from None
    except (DutError, BusLost) as error:
        no_dut = isinstance(error, DutTimeout) and rig.dut_version is None
        raise ReplayAborted(f"the replay of {folder} ended after {driver.steps} steps: {error}",
                            joined=not no_dut) from None
    except ValueError as error:                 # a logged frame this bus cannot carry (an FD frame on classic CAN)
        raise ReplayError(f"{folder}: a logged frame cannot be replayed on {spec}: {error}") from None
    finally:
        rig.close()
    replayed = logged_decisions(wire, run.contract, run.command_ids, "send", run.phase_ns)
    return _compared(run, replayed, driver.steps, dut_version=version.software_text,
                     against=f"the DUT on {dut_bus(spec)} (version {version.software_text})")


class _LockstepDriver:
    """Steps a DUT on a bus through a run's logged steps: a step's frames go out with its SYNC last; each SYNC is
    one step of the DUT, which the driver waits for (its heartbeat) before it sends anything more."""

    def __init__(self, rig: ExternalRig, sync_id: int):
        self.rig, self.sync_id = rig, sync_id
        self.steps = 0

    def drive(self, steps) -> None:
        rig = self.rig
        for t_ns, frames in steps:
            rig.now_ns = t_ns
            syncs = [m for m in frames if m.arbitration_id == self.sync_id]
            for message in [m for m in frames if m.arbitration_id != self.sync_id] + syncs:
                rig.send(_fresh(message))
                if message.arbitration_id == self.sync_id:
                    rig.wait_for_heartbeat(rig.convention.decode_sync(bytes(message.data)).counter, t_ns)
                    self.steps += 1
            rig.buses["plant"].drain()              # what arrived is in the replay's log; nothing else keeps it
            rig.observed_frames()


def _fresh(logged: can.Message) -> can.Message:
    """A logged frame to send again: its id, payload and format, not the log's stamp, channel or direction."""
    return can.Message(arbitration_id=logged.arbitration_id, is_extended_id=logged.is_extended_id,
                       is_remote_frame=logged.is_remote_frame, is_fd=logged.is_fd,
                       bitrate_switch=logged.bitrate_switch, error_state_indicator=logged.error_state_indicator,
                       dlc=logged.dlc, data=bytes(logged.data), check=False)


def _run_dut(folder: Path) -> dict[str, Any]:
    """The run's result.json `dut` block (its node, the Version an external DUT joined with), or {}."""
    try:
        dut = json.loads((folder / "result.json").read_text()).get("dut", {})
    except (OSError, ValueError, AttributeError):
        return {}
    return dut if isinstance(dut, dict) else {}


def write_replay(path: Path, comparison: ReplayComparison) -> Path:
    """The comparison as JSON at `path` (a run folder: its replay.json)."""
    path = path / "replay.json" if path.is_dir() else path
    path.write_text(json.dumps(_finite(comparison.as_dict()), indent=2) + "\n")
    return path


def add_arguments(parser) -> None:
    parser.add_argument("run", metavar="RUN_DIR", help="a run's folder (harness run --out DIR writes DIR/<plan>/)")
    parser.add_argument("--out", metavar="FILE", help="the comparison as JSON (default RUN_DIR/replay.json)")
    parser.add_argument("--bus", metavar="SPEC", default=None,
                        help="replay against the DUT on this bus (hub[:HOST:PORT], socketcan:can0, slcan:…), "
                             "started as for a run; default: the plan's node, built in this process")
    parser.add_argument("--timeout", type=float, default=30.0, metavar="S",
                        help="--bus: seconds to wait for the DUT to join, and for each heartbeat (default 30)")


def main(args) -> int:
    """`harness replay RUN_DIR [--bus SPEC]`: exit 0 the DUT decided the same, 1 it decided otherwise, 2 bad
    input (a DUT of another contract major version among it), 3 the replay over the bus could not finish (no DUT
    joined, it stopped answering, a second DUT answered, the bus went away)."""
    import sys

    from harness.sweep import SweepError, load_run

    try:
        run = load_run(args.run)
        comparison = (replay_run(run.folder, run.loaded) if args.bus is None else
                      replay_on_bus(run.folder, run.loaded, args.bus, args.timeout))
    except (SweepError, ReplayError) as error:
        print(f"harness replay: {error}", file=sys.stderr)
        return 2
    except ReplayAborted as error:
        print(f"harness replay: {error}", file=sys.stderr)
        return 3
    out = write_replay(Path(args.out) if args.out else run.folder, comparison)
    print(f"{run.loaded.plan.plan.name}: {comparison.steps} steps replayed in lockstep against {comparison.against}"
          f": {len(comparison.only_realtime)} event(s) only in the run, {len(comparison.only_lockstep)} only in the "
          f"replay, {comparison.command_steps_differing} of {comparison.command_steps} commands differ"
          f"{_unanswered(comparison)}; {out}")
    if comparison.same_dut is False:
        print(f"harness replay: the DUT that answered announced version {comparison.dut_version}, the run's "
              f"{comparison.run_dut_version}: not the same DUT", file=sys.stderr)
    return 1 if comparison.differences else 0


def _unanswered(comparison: ReplayComparison) -> str:
    parts = [f"{count} SYNC{'s' if count > 1 else ''} answered {where} only" for count, where in
             ((comparison.unanswered_in_run, "in the replay"), (comparison.unanswered_in_replay, "in the run"))
             if count]
    return f" ({', '.join(parts)}: not compared)" if parts else ""
