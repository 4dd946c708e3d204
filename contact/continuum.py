"""`contact.continuum:ContinuumNode` — the DUT for a continuum robot (`config.robot`, one of contact.robots: the
tendon-driven Tendril, the default, or the pneumatic OctArm): it sees only the bus. Each step (on SYNC) it checks
and decodes the sensor and goal frames, runs the detectors and the goal tracker, and sends its actuator commands,
contact events, obstacle-map entries, diagnostics (`diag`), the heartbeat, its mode and its version. A lost,
frozen or corrupted sensor frame is counted and never becomes a contact event; a SYNC or goal frame that does not
decode (wrong length) is counted and ignored.
Runs in-process under the rig or as its own process: `python -m contact.continuum --bus hub`."""
from __future__ import annotations

import math
from collections import Counter, deque
from typing import Any

import can

from buscontract.codec import CodecError, codecs_for
from buscontract.contract import detector_flags, diag_signals
from buscontract.goals import goal_message_names
from buscontract.e2e import E2EChecker, E2ESender, FrameStatus
from buscontract.events import ContactEvent, EventEncoder, FrameStatusCounts, MapEntry
from buscontract.dutprocess import run_dut_process
from buscontract.frames import BRS, ERROR, FD, codec_flags, frame_io
from buscontract.sync import SyncConvention
from contact.controller import GoalTracker, ObstacleMap
from contact.presets import load_preset
from contact.robots import find_continuum_robot
from contact.sensing import DetectorBank

VERSION = (0, 2, 0)
CONTRACT = "tendril"                # the contract key (buscontract) this node speaks unless config.robot names one
#: the bus contract of each robot this node was written against (its Version frame says so)
CONTRACT_VERSIONS = {"tendril": (1, 1), "octarm": (1, 0)}
CONTRACT_VERSION = CONTRACT_VERSIONS[CONTRACT]
EVENT_SPACING_NS = 10_000_000       # the contract's minimum interval between contact events
DEFAULT_PRESET = "tuned-static"
GUARD_SAMPLES = 12                  # after a bad or missing sensor frame, no event for this many samples
MODE_IDS = {"idle": 0, "hold": 1, "move_to": 2, "circumnutation": 3, "trajectory": 4, "tap": 5, "safe_stop": 6}


class ContinuumNode:
    version = VERSION
    contract_version = CONTRACT_VERSION

    def __init__(self, bus: can.BusABC, diag: can.BusABC | None = None, preset: str | None = None,
                 config: dict[str, Any] | None = None):
        self.bus, self.diag = bus, diag
        # the frame-level API (buscontract.frames) where the bus has it, adapters over python-can otherwise
        self._send_frame, self._drain_frames = frame_io(bus)
        self._send_diag_frame = frame_io(diag)[0] if diag is not None else None
        self.robot = (config or {}).get("robot", CONTRACT)
        robot = self.continuum = find_continuum_robot(self.robot)
        config = {**robot.config_defaults, **(config or {})}
        known = {"robot", "thresholds", *robot.config_defaults}
        unknown = set(config) - known
        if unknown:
            raise ValueError(f"ContinuumNode: unknown config key(s) {', '.join(sorted(unknown))} for the {self.robot} "
                             f"(known: {', '.join(sorted(known))})")
        if config["actuation"] not in robot.commands:
            raise ValueError(f"ContinuumNode: config.actuation = {config['actuation']!r} is not one of the "
                             f"{self.robot}'s: {', '.join(robot.commands)}")
        self.contract_version = CONTRACT_VERSIONS[self.robot]
        self.bank = DetectorBank.from_preset(self.robot, preset or DEFAULT_PRESET, config.get("thresholds"))
        self.thresholds = self.bank.thresholds()
        self.actuation = config["actuation"]
        self.drive = robot.actuation(self.bank.preset, config)
        sections = self.bank.model.sections
        # an extensible robot starts at the lengths of its nominal pressure (None for the inextensible Tendril)
        start = self.drive.nominal_lengths((0.0,) * (2 * sections))
        self.tracker = GoalTracker(sections, None if start is None else tuple(start))
        self.map = ObstacleMap()
        self._wire()
        self.sync: Any = None
        self.frames = Counter()            # (message, status) -> frames seen
        self.missing_frames = 0            # sensor frames in the counter gaps (`frames` counts only arrivals)
        self.unreadable = Counter()        # SYNC and goal frames that do not decode, by message
        self._guard = GUARD_SAMPLES        # no events until the filters have settled
        self._lengths = self._efforts = None
        self._queued_events: deque[ContactEvent] = deque()
        self._last_event_ns: int | None = None
        self.events_sent = 0

    @classmethod
    def offline_path(cls, preset: str | None = None, config: dict[str, Any] | None = None) -> str | None:
        """The "module:function" the preset names for replaying a recorded run (threshold sweeps), or None."""
        robot = (config or {}).get("robot", CONTRACT)
        return load_preset(robot, preset or DEFAULT_PRESET).offline

    def _wire(self) -> None:
        codecs = codecs_for(self.robot)
        self.codecs = codecs
        self.sync_convention = SyncConvention.for_robot(self.robot)
        robot = self.continuum
        self.checkers = {codecs[name].frame_id: (name, E2EChecker(codecs[name])) for name in robot.sensor_messages}
        self._data_widths = {name: len(codecs[name].signal_names) - len(e2e_signal_indices(checker))
                             for name, checker in self.checkers.values()}
        goals = goal_message_names(self.robot)
        self.goal_names = goals
        self.goal_ids = {codecs[message].frame_id: goal for goal, message in goals.items()}
        self.trajectory_checker = E2EChecker(codecs[goals["trajectory"]]) if "trajectory" in goals else None
        self._length_not_available = _length_not_available(codecs[goals["hold"]])
        self.estop_checker = E2EChecker(codecs[goals["estop"]])
        self.command = E2ESender(codecs[robot.commands[self.actuation]])
        layouts = [self.command.codec.layouts[self.command.codec.index(n)] for n in self.command.data_signals]
        self._command_limits = [(-math.inf if f.minimum is None else f.minimum,
                                 math.inf if f.maximum is None else f.maximum) for f in layouts]
        self.saturated = 0                 # commands held at the actuators' range (the DBC's signal limits)
        self.events = EventEncoder(self.robot)
        self.diag_codec = codecs_for(self.robot, diag=True, strict=False)["DetectorOutputs"] if self.diag else None
        if self.diag_codec is not None:
            self._diag_detectors, self._diag_order = self._diag_layout()
        self._command_flags = codec_flags(self.command.codec)
        self.mode_codec = codecs["ControllerMode"]
        self.version_codec = codecs["Version"]
        self.stopped = False

    # --- receiving -------------------------------------------------------------------------------------------

    def _receive(self, frame_id: int, data: bytes) -> None:
        try:
            if frame_id == self.sync_convention.sync.frame_id:
                self.sync = self.sync_convention.decode_sync(data)
            elif frame_id in self.checkers:
                self._sensor_frame(frame_id, data)
            elif frame_id in self.goal_ids:
                self._goal(self.goal_ids[frame_id], data)
        except CodecError as error:        # checked sensor frames never get here: their length is checked first
            self.unreadable[str(error).split(":", 1)[0]] += 1

    def _sensor_frame(self, frame_id: int, data: bytes) -> None:
        name, checker = self.checkers[frame_id]
        check = checker.check(data)
        status = check.status
        self.frames[(name, status.value)] += 1
        if status is not FrameStatus.OK:
            self._guard = GUARD_SAMPLES    # a gap or a bad frame: the next samples must not make events
            self.missing_frames += check.lost
            if not check.usable:
                return
        values = checker.codec.decode(data)
        if name == self.continuum.length_message:
            self._lengths = values[:self._data_widths[name]]
        elif name == self.continuum.effort_message:
            self._efforts = values[:self._data_widths[name]]

    def _goal(self, goal: str, data: bytes) -> None:
        now = self._now_s()
        codec = self.codecs[self.goal_names[goal]]
        if goal == "estop":
            if self.estop_checker.check(data).usable and codec.decode(data)[0] >= 0.5:
                self.stopped = True
            return
        if goal == "trajectory" and not self.trajectory_checker.check(data).usable:
            return
        values = codec.decode(data)
        bends = 2 * self.bank.model.sections
        if goal == "hold":
            self.tracker.hold(tuple(values[:bends]), now, self._goal_lengths(values[:bends], values[bends:]))
        elif goal == "move_to":
            *lengths, duration = values[bends:len(codec.signal_names)]
            self.tracker.move_to(tuple(values[:bends]), duration, now, self._goal_lengths(values[:bends], lengths))
        elif goal == "circumnutation":
            self.tracker.circumnutate(values[0], values[1], bool(values[2]), now)
        elif goal == "trajectory":
            self.tracker.trajectory_point((values[0], values[1]), now)
        elif goal == "tap":
            if values[0] >= 0.5:
                self.tracker.start_tapping(values[1], values[2], int(values[3]))
            else:
                self.tracker.stop_tapping()
        elif goal == "enable":
            self.tracker.enabled = bool(values[0])

    def _goal_lengths(self, bends, lengths) -> tuple[float, ...] | None:
        """The goal's section lengths (extensible sections): 0, or a not-available value, is the actuation's nominal
        length at these bends."""
        if not lengths:
            return None
        given = [value if 0.0 < value < self._length_not_available else 0.0 for value in lengths]
        nominal = self.drive.nominal_lengths(bends) if 0.0 in given else None
        return tuple(value if value > 0.0 else nominal[j] for j, value in enumerate(given))

    def _now_s(self) -> float:
        return self.sync.time_ns / 1e9 if self.sync is not None else 0.0

    # --- the step --------------------------------------------------------------------------------------------

    def step(self, now_ns: int) -> None:
        self._lengths = self._efforts = None
        for frame_id, flags, data in self._drain_frames():
            if not flags & ERROR:
                self._receive(frame_id, data)
        if self.sync is None:
            return
        t_ns = self.sync.time_ns
        if self._lengths is not None and self._efforts is not None:
            self.bank.update(t_ns, self._lengths, self._efforts)
            self._detect(t_ns)
        else:
            self._guard = GUARD_SAMPLES
            self.bank.skip(t_ns)
        self._command(t_ns)
        self._report(t_ns)

    def _detect(self, t_ns: int) -> None:
        if self._guard > 0:
            self._guard -= 1
            self.bank.discard_events()
            return
        if self.bank.onsets():  # react at once: back off (tap mode), note where the tip is
            self.tracker.on_contact(self.bank.bends, t_ns / 1e9)
            self.map.add(self.bank.tip_position())
        self._queued_events.extend(self.bank.take_events())

    def _command(self, t_ns: int) -> None:
        bends, lengths = self.tracker.update(t_ns / 1e9), self.tracker.lengths
        if self.stopped or not self.tracker.enabled:
            if self.bank.valid:   # hold where the robot is
                bends, lengths = self.bank.bends, self.bank.section_lengths
        values = self.drive.command(bends, lengths)
        held = [min(max(v, low), high) for v, (low, high) in zip(values, self._command_limits)]
        if held != list(values):
            self.saturated += 1
        self.bank.commanded(held)
        self._send(self.command.codec.frame_id, self.command.encode(held), self._command_flags)

    def _report(self, t_ns: int) -> None:
        if self._queued_events and (self._last_event_ns is None
                                    or t_ns - self._last_event_ns >= EVENT_SPACING_NS):
            event = self._queued_events.popleft()
            for frame_id, data in self.events.event(event):
                self._send(frame_id, data)
            self._last_event_ns = t_ns
            self.events_sent += 1
        elif self.map.pending and (self._last_event_ns is None or t_ns - self._last_event_ns >= EVENT_SPACING_NS):
            index = self.map.pending.pop(0)
            frame_id, data = self.events.map_entry(MapEntry(index, self.map.entries[index], True))
            self._send(frame_id, data)
            self._last_event_ns = t_ns
        if t_ns % 100_000_000 == 0:
            mode = "safe_stop" if self.stopped else ("tap" if self.tracker.tap else self.tracker.goal.kind)
            self._send(self.mode_codec.frame_id, self.mode_codec.encode(
                (MODE_IDS.get(mode, 0), self.continuum.mode_ids[self.actuation], 0)))
            self._send(*self.events.frame_status(self.frame_status()))
        if t_ns % 1_000_000_000 == 0:
            self._send(self.version_codec.frame_id, self.version_codec.encode((*self.contract_version, *VERSION, 0)))
        if self.diag is not None:
            self._send_diag(t_ns)
        self._send(self.sync_convention.heartbeat.frame_id,
                   self.sync_convention.ready_heartbeat(self.sync.counter, self.tracker.enabled, self.stopped))

    def frame_status(self) -> FrameStatusCounts:
        """The sensor frames rejected so far, as the SensorFrameStatus report carries them."""
        return FrameStatusCounts.tally(self.frames, self.missing_frames)

    def _send_diag(self, t_ns: int) -> None:
        """Every detector's output of this sample, as raw values (the time stays an exact integer of ns)."""
        detectors = self._diag_detectors
        direction = self.bank.dim_direction()
        sources = [self.sync.counter, int(t_ns), direction[0], direction[1], direction[2]]
        sources.extend([math.nan if d is None else d.value for d in detectors])
        sources.extend([0 if d is None else int(d.above) for d in detectors])
        codec = self.diag_codec
        data = codec.encode_raw([sources[i] for i in self._diag_order])
        self._send_diag_frame(codec.frame_id, data, FD | BRS)

    def _diag_layout(self) -> tuple[list, list[int]]:
        """The detectors in the diag DBC's order (None where the preset runs none) and, for each diag signal in
        codec order, its place in the per-sample source list of `_send_diag`."""
        outputs, flags = diag_signals(self.robot), detector_flags(self.robot)
        detectors = [self.bank.detectors.get(detector) for detector in outputs]
        places = {"DiagSyncCounter": 0, "DiagSampleTime": 1, "DimDirectionX": 2, "DimDirectionY": 3,
                  "DimDirectionZ": 4}
        places.update({signal: 5 + k for k, signal in enumerate(outputs.values())})
        places.update({flags[detector]: 5 + len(outputs) + k for k, detector in enumerate(outputs)})
        return detectors, [places[name] for name in self.diag_codec.signal_names]

    def _send(self, frame_id: int, data: bytes, flags: int = 0) -> None:
        self._send_frame(frame_id, data, flags)    # 11-bit ids; classic unless the DBC makes the message FD


def _length_not_available(codec) -> float:
    """The physical value a goal's length signal carries when it is not available (inf: no length signals)."""
    layouts = [layout for name, layout in zip(codec.signal_names, codec.layouts) if "Length" in name]
    if not layouts or layouts[0].not_available is None:
        return math.inf
    return layouts[0].physical(layouts[0].not_available) - 0.5 * abs(layouts[0].scale)


def e2e_signal_indices(checker: E2EChecker) -> list[int]:
    """The positions of a checked message's counter and CRC among its signals."""
    return [i for i in (checker.layout.counter_index, checker.layout.crc_index) if i is not None]


def main(argv: list[str] | None = None) -> int:
    def preset_argument(parser) -> None:
        parser.add_argument("--preset", default="tuned-static", help="detector preset of contact/presets/<robot>.toml")

    return run_dut_process("python -m contact.continuum", __doc__,
                           lambda stepper, args, config: ContinuumNode(stepper, None, args.preset, config),
                           preset_argument, argv, contract=lambda config: config.get("robot", CONTRACT))


if __name__ == "__main__":
    raise SystemExit(main())
