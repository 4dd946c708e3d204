"""`contact.arm:ArmNode` — the DUT for the torque-sensing arm (paper 2): it sees only the bus. Each step (on SYNC) it
checks and decodes the joint torques, motor angles and skin frames and the goals; detects contacts (`torque`,
`torque_rate`, `mo`), locates them on the skin, estimates the force vector and the object's stiffness during the
contact transition, and drives the motors: PD with gravity compensation in free motion, paper 2's admittance on
contact. It sends the torque commands, contact events, force, location, stiffness, mode, diagnostics, heartbeat
and version. Runs in-process under the rig or as its own process: `python -m contact.arm --bus hub`."""
from __future__ import annotations

import math
from collections import Counter, deque
from typing import Any

import can
import numpy as np

from buscontract.codec import CodecError, codecs_for
from buscontract.contract import detector_flags, diag_signals
from buscontract.dutprocess import run_dut_process
from buscontract.e2e import E2EChecker, E2ESender, FrameStatus
from buscontract.events import ContactEvent, EventEncoder, FrameStatusCounts
from buscontract.frames import BRS, ERROR, FD, codec_flags, frame_io
from buscontract.goals import goal_message_names
from buscontract.sync import SyncConvention
from contact.arm_control import ArmController
from contact.arm_detectors import ArmEstimator
from contact.arm_force import estimate_force
from contact.arm_model import FOREARM, JOINTS
from contact.arm_surface import SurfaceFollower, SurfaceGoal
from contact.sensing import DetectorBank
from contact.stiffness import MATERIAL_CLASSES, StiffnessEstimate, StiffnessEstimator, StiffnessModel
from contact.stiffness_fit import LinkStiffnessFit
from contact.tactile import SkinGeometry, find_contacts

VERSION = (0, 1, 0)
CONTRACT = "arm"
CONTRACT_VERSION = (1, 0)
EVENT_SPACING_NS = 10_000_000       # the contract's minimum interval between contact events
REPORT_NS = 10_000_000              # ContactForce while in contact, and the skin's period
LOCATION_SPACING_NS = 2_000_000     # ContactLocation: at most one frame per 2 ms
GUARD_SAMPLES = 12                  # after a bad or missing sensor frame, no event for this many samples
STARTUP_S = 1.0                     # s: no contact is reported before the brakes are off and the bias tracker settled
ESTIMATION_TIMEOUT_S = 0.1          # s: the longest the stiff PD presses on after a detection for the estimate
SKIN_FLOOR = 0.15                   # N: a taxel below is noise (half a count rms; 4 counts are 0.157 N)
STIFFNESS_JOINT = 3                 # paper 2 estimates on joint 4 (0-based 3), the one its pose loads
CONFIDENT = 0.9                     # the least confidence in a safe/dangerous call the admittance set follows
MODE_IDS = {"idle": 0, "hold": 1, "move_to": 2, "trajectory": 3, "surface_follow": 4, "contact": 5,
            "estimation": 6, "admittance": 7, "safe_stop": 8, "fault": 9, "free_motion": 10}
SENSOR_MESSAGES = ("JointTorques", "MotorAngles", "SkinTaxels1", "SkinTaxels2")
MAX_LOCATIONS = 7                   # contacts ContactLocation can index (LocationIndex 0..6)
LINK_IDS = {"upper_arm": 1, "forearm": 2}


class ArmNode:
    version = VERSION
    contract_version = CONTRACT_VERSION

    def __init__(self, bus: can.BusABC, diag: can.BusABC | None = None, preset: str | None = None,
                 config: dict[str, Any] | None = None):
        self.bus, self.diag = bus, diag
        self._send_frame, self._drain_frames = frame_io(bus)
        self._send_diag_frame = frame_io(diag)[0] if diag is not None else None
        config = dict(config or {})
        unknown = set(config) - {"thresholds", "robot"}
        if unknown:
            raise ValueError(f"ArmNode: unknown config key(s) {', '.join(sorted(unknown))} (known: robot, "
                             f"thresholds)")
        if config.get("robot", CONTRACT) != CONTRACT:
            raise ValueError(f"ArmNode: config.robot = {config['robot']!r}: this node drives the arm only")
        self.bank = DetectorBank.from_preset(CONTRACT, preset or "paper2", config.get("thresholds"), ArmEstimator)
        self.thresholds = self.bank.thresholds()
        self.model, self.preset = self.bank.preset.model, self.bank.preset
        self.sample_time = self.preset.settings.sample_time
        self.controller: ArmController | None = None        # built at the first sample: it starts where the arm is
        stiffness_model = StiffnessModel(joint_stiffness=self.model.K_r, torque_lsb=self.model.torque_lsb[STIFFNESS_JOINT])
        self.stiffness = StiffnessEstimator(stiffness_model)
        self.link_fit = LinkStiffnessFit(self._inertia_row, STIFFNESS_JOINT, self.model.K_J[STIFFNESS_JOINT],
                                         stiffness_model, sample_time=self.sample_time)
        self.skin = SkinGeometry(link_radius=self.model.link_radius)
        self.weights = [lsb ** -2 for lsb in self.model.torque_lsb]
        self._wire()
        self.sync: Any = None
        self.frames = Counter()
        self.missing_frames = 0
        self.unreadable = Counter()
        self._guard = GUARD_SAMPLES
        self._torques = self._angles = None
        self._previous_angles: list[float] | None = None
        self._previous_angles_ns = 0
        self._last_command: list[float] | None = None
        self._lost_samples = 0
        self._pending_goal: tuple[str, tuple] | None = None     # a goal that came before the first sample
        self._located = 0                                      # contacts in the last ContactLocation round
        self._taxels = [0.0] * self.skin.taxel_count
        self._skin_halves: set[str] = set()             # the skin frames come since the last location
        self.contacts: tuple = ()                     # the skin's contacts at the last skin frame
        self.phase = "free"                           # free -> estimation -> admittance (MODE_IDS)
        self._detected_at = 0.0
        self.estimate: StiffnessEstimate | None = None
        self.surface: SurfaceFollower | None = None       # the surface goal's follower while one is active
        self.fault: str | None = None                     # why the node stopped a goal (ControllerMode "fault")
        self._two_level: StiffnessEstimate | None = None        # paper 2's estimate, the fit's fallback
        self._queued_events: deque[ContactEvent] = deque()
        self._locations: deque[tuple] = deque()
        self._last_event_ns: int | None = None
        self._last_location_ns: int | None = None
        self._last_mode: int | None = None
        self.stopped, self.enabled = False, True
        self.events_sent = 0

    def _wire(self) -> None:
        codecs = codecs_for(CONTRACT, strict=False)
        self.codecs = codecs
        self.sync_convention = SyncConvention.for_robot(CONTRACT)
        self.checkers = {codecs[name].frame_id: (name, E2EChecker(codecs[name])) for name in SENSOR_MESSAGES}
        goals = goal_message_names(CONTRACT)
        self.goal_names = goals
        self.goal_ids = {codecs[message].frame_id: goal for goal, message in goals.items()}
        self.trajectory_checker = E2EChecker(codecs[goals["trajectory"]])
        self.trajectory_period = codecs[goals["trajectory"]].message.cycle_time * 1e-3
        self.estop_checker = E2EChecker(codecs[goals["estop"]])
        self.command = E2ESender(codecs["TorqueCommand"])
        self._command_flags = codec_flags(self.command.codec)
        self.events = EventEncoder(CONTRACT)
        self.report_codecs = {name: (codecs[name], codec_flags(codecs[name]))
                              for name in ("ContactForce", "ContactLocation", "StiffnessEstimate")}
        self.diag_codec = codecs_for(CONTRACT, diag=True, strict=False)["DetectorOutputs"] if self.diag else None
        if self.diag_codec is not None:
            self._diag_order = self._diag_layout()
        self.mode_codec, self.version_codec = codecs["ControllerMode"], codecs["Version"]

    # --- receiving -------------------------------------------------------------------------------------------

    def _receive(self, frame_id: int, data: bytes) -> None:
        try:
            if frame_id == self.sync_convention.sync.frame_id:
                self.sync = self.sync_convention.decode_sync(data)
            elif frame_id in self.checkers:
                self._sensor_frame(frame_id, data)
            elif frame_id in self.goal_ids:
                self._goal(self.goal_ids[frame_id], data)
        except CodecError as error:
            self.unreadable[str(error).split(":", 1)[0]] += 1

    def _sensor_frame(self, frame_id: int, data: bytes) -> None:
        name, checker = self.checkers[frame_id]
        check = checker.check(data)
        self.frames[(name, check.status.value)] += 1
        if check.status is not FrameStatus.OK:
            self._guard = GUARD_SAMPLES
            self.missing_frames += check.lost
            if not check.usable:
                return
        values = _available(checker.codec, data)
        if name == "JointTorques":
            self._torques = values if all(map(math.isfinite, values)) else None     # a dropout: no sample
        elif name == "MotorAngles":
            self._angles = values if all(map(math.isfinite, values)) else None
        else:                                     # a skin half: taxels 1-30 or 31-60 (a dropped taxel reads 0)
            first = 0 if name == "SkinTaxels1" else len(values)
            self._taxels[first:first + len(values)] = [v if math.isfinite(v) else 0.0 for v in values]
            self._skin_halves.add(name)

    def _goal(self, goal: str, data: bytes) -> None:
        codec = self.codecs[self.goal_names[goal]]
        if goal == "estop":
            if self.estop_checker.check(data).usable and codec.decode(data)[0] >= 0.5:
                self.stopped = True
            return
        if goal == "trajectory" and not self.trajectory_checker.check(data).usable:
            return
        if goal == "surface_follow":
            values = self._surface_goal(codec, data)
            if values is None:
                return                             # refused: the node goes on with what it was doing
        else:
            values = codec.decode(data)
        if goal == "enable":
            self.enabled = bool(values[0])
            return
        if self.controller is None:
            self._pending_goal = (goal, tuple(values))     # applied at the first sample, where the arm starts
            return
        self._apply_goal(goal, values)

    def _apply_goal(self, goal: str, values) -> None:
        now = self._now_s()
        if goal == "trajectory" and (self.phase != "free" or self.surface is not None):
            return                                 # a contact holds the arm; a streamed point does not end it
        self.fault = None
        if goal in ("hold", "move_to"):
            self._leave_contact(now)
        if goal == "surface_follow":
            self._follow_surface(values[0], now)
        elif goal == "hold":
            self.controller.goal.hold(values[:JOINTS], now)
        elif goal == "move_to":
            self.controller.goal.move_to(values[:JOINTS], values[JOINTS], now)
        elif goal == "trajectory":
            self.controller.goal.trajectory_point(values[:JOINTS], now, self.trajectory_period)

    def _surface_goal(self, codec, data: bytes) -> tuple[SurfaceGoal] | None:
        """Paper 2's Fig. 9 goal: force [N], speed [m/s], direction (x, y, z); one not available or out of range
        is counted unreadable and refused (None)."""
        values = _available(codec, data, trailer=0)
        try:
            return (SurfaceGoal(values[0], values[1], tuple(values[2:5])),)
        except ValueError:
            self.unreadable[self.goal_names["surface_follow"]] += 1
            return None

    def _follow_surface(self, goal: SurfaceGoal, now: float) -> None:
        """Start following (from a contact too: the follower starts where the links are meant to be), or give the
        running follower its new goal."""
        if self.surface is None:
            self._leave_contact(now)
        self.surface = self.controller.follow(goal, now)

    def _now_s(self) -> float:
        return self.sync.time_ns / 1e9 if self.sync is not None else 0.0

    # --- the step --------------------------------------------------------------------------------------------

    def step(self, now_ns: int) -> None:
        self._torques = self._angles = None
        for frame_id, flags, data in self._drain_frames():
            if not flags & ERROR:
                self._receive(frame_id, data)
        if self.sync is None:
            return
        t_ns = self.sync.time_ns
        usable = self._torques is not None and self._angles is not None
        self.bank.update(t_ns, self._torques, self._angles, in_contact=self._holding_bias(),
                         inertial=self._planned_inertia(t_ns * 1e-9))
        state = self.bank.state
        if usable and state.valid:
            if self.controller is None:
                self.controller = ArmController(self.model, self.preset.control, self.sample_time,
                                                state.link_angles)
                self._guard = round(STARTUP_S / self.sample_time)
                if self._pending_goal is not None:
                    self._apply_goal(*self._pending_goal)
            self._detect(t_ns, state)
        else:
            self._guard = GUARD_SAMPLES
        if len(self._skin_halves) == 2:           # the image is whole: both halves of this skin cycle
            self._skin_halves.clear()
            self._locate(t_ns, state)
        self._command(t_ns, state, usable)
        self._report(t_ns, state)

    def _detect(self, t_ns: int, state) -> None:
        t = t_ns * 1e-9
        if self.surface is not None:
            self._follow(state)
            return
        if self.phase != "admittance":
            self._estimate_stiffness(t, state)
        if self._guard > 0:
            self._guard -= 1
            self.bank.discard_events()
            return
        onset = bool(self.bank.onsets()) or any(logic.active for logic in self.bank.logic.values())
        if onset and self.phase == "free":       # (an event still open after a guard is a contact too)
            self.phase, self._detected_at = "estimation", t   # the stiff PD keeps moving through the transition
        if self.phase == "estimation" and (self.estimate is not None or t - self._detected_at > ESTIMATION_TIMEOUT_S):
            self.phase = "admittance"
            estimate = self.estimate or self.link_fit.best() or self._two_level
            self.controller.contact(t)
            # an estimate out of time may be poorly resolved: unless its call is sure, yield as from a hard object
            sure = estimate is not None and estimate.confidence >= CONFIDENT
            self.controller.comply(estimate.dangerous if sure else None)
            if estimate is not None:
                self._send_stiffness(estimate)
            self.estimate = estimate
            self._forget_stiffness()               # the next contact gets an estimate of its own
        self._queued_events.extend(self.bank.take_events())

    def _follow(self, state) -> None:
        """A sample of surface following: the expected contact is no transition to estimate; its events are
        reported as any contact's, and the force at the follower's contact point steers it."""
        guarded = self._guard > 0
        if guarded:
            self._guard -= 1
            self.bank.discard_events()
        else:
            self._queued_events.extend(self.bank.take_events())
        touching = not guarded and any(logic.active for logic in self.bank.logic.values())
        force = self._surface_force(state) if self.surface.phase != "approach" or touching else None
        self.surface.step(None if force is None else force.force, touching)
        if self.surface.phase in ("stopping", "lost"):
            self.fault = (f"surface_follow: no surface within {self.preset.control.surface_search_distance} m "
                          "along the approach or below the touch")
        if self.surface.phase == "lost":
            self._leave_contact(state.t)           # the links hold where the follower came to rest

    def _surface_force(self, state):
        kinematics = self.bank.estimator.kinematics
        jacobian = kinematics.point_jacobian(state.link_angles, FOREARM, self.surface.point)
        return estimate_force(jacobian, state.residual, self.weights)

    def _estimate_stiffness(self, t: float, state) -> None:
        """Feed both estimates of the transition (D-arm-18): paper 2's two levels, whose "rigid" is final at once
        (the link stopped: nothing moves to fit), and the link-side fit, which is the estimate otherwise. Both read
        the torque the object puts against the joint's motion and the travel into it, positive whichever way the
        joint turns."""
        _, rate = self.controller.goal.at(t)
        sense = 1.0 if rate[STIFFNESS_JOINT] >= 0.0 else -1.0
        lever = self._lever()
        static = -sense * float(state.residual[STIFFNESS_JOINT])
        two_level = self.stiffness.update(t, static, sense * float(self._angles[STIFFNESS_JOINT]), lever)
        if two_level is not None:
            self._two_level = two_level
            if two_level.material == "rigid":
                self.estimate = two_level
        link_torque = float(state.measured_torques[STIFFNESS_JOINT] - state.gravity_torques[STIFFNESS_JOINT])
        fitted = self.link_fit.update(t, state.link_angles, link_torque, static, sense, lever)
        if fitted is not None and self.estimate is None:
            self.estimate = fitted

    def _forget_stiffness(self) -> None:
        self.stiffness.reset()
        self.link_fit.reset()
        self._two_level = None

    def _inertia_row(self, link_angles) -> list[float]:
        return list(self.bank.estimator.kinematics.mass_matrix(link_angles)[STIFFNESS_JOINT])

    def _planned_inertia(self, t: float) -> list[float] | None:
        """M(q_d) q̈_d of the goal's planned acceleration (None outside a move's ramps, and in a contact, where the
        goal stops)."""
        if self.surface is not None:       # the approach's and the stop's ramps are planned; a force loop's not
            if self.surface.phase not in ("approach", "stopping"):
                return None
            return self.bank.estimator.kinematics.mass_times(self.surface.q, self.surface.acceleration)
        if self.controller is None or self.phase == "admittance":
            return None
        acceleration = self.controller.goal.acceleration(t)
        if not acceleration.any():
            return None
        target, _ = self.controller.goal.at(t)
        return self.bank.estimator.kinematics.mass_times(target, acceleration)

    def _holding_bias(self) -> bool:
        """Whether the bias trackers must hold still: in a contact (a contact is not a bias). Outside one they
        follow the sensors' error drifting with the pose in a move; a slow approach into a soft object loses some
        of its rise to them (docs/decisions/arm.md, D-arm-12)."""
        if self.surface is not None:
            return self.surface.phase != "approach"
        return self.phase != "free"

    def _lever(self) -> float | None:
        """P_C: the lever of the strongest skin contact's normal force about joint 4, its distance along the forearm
        times cos ψ (None: the skin sees none)."""
        if not self.contacts:
            return None
        return self.contacts[0].along * math.cos(self.contacts[0].angle)

    def _leave_contact(self, now: float) -> None:
        self.phase = "free"
        self.estimate = None
        self._forget_stiffness()
        self.surface = None
        self.controller.free(now)

    def _locate(self, t_ns: int, state) -> None:
        try:
            self.contacts = find_contacts(self._taxels, self.skin, SKIN_FLOOR)
        except ValueError:
            self.contacts = ()
            return
        if not state.valid:
            return
        frames = self.bank.estimator.kinematics.frames(state.link_angles)
        rotation, origin = frames[FOREARM][:3, :3], frames[FOREARM][:3, 3]
        rounds = []                                # this skin frame's locations replace any not yet sent
        for index, contact in enumerate(self.contacts[:MAX_LOCATIONS]):
            point = rotation @ np.asarray(contact.point) + origin
            rounds.append((*point, LINK_IDS["forearm"], 0, index, 1))
        located = len(rounds)
        rounds.extend((None, None, None, LINK_IDS["forearm"], 0, index, 0) for index in range(located, self._located))
        self._located = located
        self._locations = deque(rounds)

    # --- commanding ------------------------------------------------------------------------------------------

    def _command(self, t_ns: int, state, usable: bool) -> None:
        if self.stopped:
            return                                 # the plant's safe state takes over (brakes, no torque)
        if not usable or self.controller is None or not state.valid:
            self._lost_samples += 1
            if self._last_command is not None and self._lost_samples <= self.preset.settings.bridge:
                command = self._last_command       # a short gap: the last command holds
            else:
                command = [0.0] * JOINTS + [1.0] * JOINTS   # nothing to act on: the brakes on, no torque
            self._send(self.command.codec.frame_id, self.command.encode(command), self._command_flags)
            return
        self._lost_samples = 0
        angles = self._angles
        previous = self._previous_angles or angles
        elapsed = max((t_ns - self._previous_angles_ns) * 1e-9, self.sample_time) if self._previous_angles else 1.0
        motor_rates = [(a - b) / elapsed for a, b in zip(angles, previous)]
        self._previous_angles, self._previous_angles_ns = angles, t_ns
        if not self.enabled and (self.controller.goal.kind != "hold" or self.surface is not None):
            self._leave_contact(t_ns * 1e-9)       # disabled: hold, a surface follower too
            self.controller.goal.hold(state.link_angles, t_ns * 1e-9)
        torques = self.controller.command(t_ns * 1e-9, angles, motor_rates, state.link_rates, state.residual)
        self._last_command = torques + [0.0] * JOINTS
        self._send(self.command.codec.frame_id, self.command.encode(self._last_command), self._command_flags)

    # --- reporting -------------------------------------------------------------------------------------------

    def _report(self, t_ns: int, state) -> None:
        if self._queued_events and (self._last_event_ns is None or t_ns - self._last_event_ns >= EVENT_SPACING_NS):
            for frame_id, data in self.events.event(self._queued_events.popleft()):
                self._send(frame_id, data)
            self._last_event_ns = t_ns
            self.events_sent += 1
        in_contact = self.phase != "free" or (self.surface is not None and self.surface.phase != "approach")
        if in_contact and state.valid and t_ns % REPORT_NS == 0:
            self._send_force(state)
        if self._locations and (self._last_location_ns is None
                                or t_ns - self._last_location_ns >= LOCATION_SPACING_NS):
            self._send_report("ContactLocation", self._locations.popleft())
            self._last_location_ns = t_ns
        mode = MODE_IDS[self._mode()]
        if t_ns % 100_000_000 == 0 or mode != self._last_mode:
            self._send(self.mode_codec.frame_id, self.mode_codec.encode(
                (mode, 0, int(self.controller is not None and self.surface is None
                              and self.controller.goal.reached(t_ns * 1e-9)))))
            self._last_mode = mode
        if t_ns % 100_000_000 == 0:
            self._send(*self.events.frame_status(self.frame_status()))
        if t_ns % 1_000_000_000 == 0:
            self._send(self.version_codec.frame_id, self.version_codec.encode((*CONTRACT_VERSION, *VERSION, 0)))
        if self.diag is not None:
            self._send_diag(t_ns, state)
        self._send(self.sync_convention.heartbeat.frame_id,
                   self.sync_convention.ready_heartbeat(self.sync.counter, self.enabled, self.stopped))

    def _mode(self) -> str:
        if self.stopped:
            return "safe_stop"
        if self.fault is not None:
            return "fault"
        if self.surface is not None:
            return "surface_follow"
        if self.phase != "free":
            return self.phase
        return "idle" if self.controller is None else self.controller.goal.kind

    def _send_force(self, state) -> None:
        """The force on the forearm at the skin's contact point (paper 2 locates it with the skin), or at the
        surface follower's."""
        if self.surface is not None:
            estimate = self._surface_force(state)
        elif self.contacts:
            kinematics = self.bank.estimator.kinematics
            jacobian = kinematics.point_jacobian(state.link_angles, FOREARM, self.contacts[0].point)
            estimate = estimate_force(jacobian, state.residual, self.weights)
        else:
            return
        condition = estimate.condition if math.isfinite(estimate.condition) else 1e30
        self._send_report("ContactForce", (*estimate.force, condition, LINK_IDS["forearm"],
                                           int(estimate.unobservable is not None), int(not estimate.reliable)))

    def _send_stiffness(self, estimate: StiffnessEstimate) -> None:
        k_o = estimate.k_o if math.isfinite(estimate.k_o) else None
        self._send_report("StiffnessEstimate", (k_o, estimate.k_i, MATERIAL_CLASSES.index(estimate.material),
                                                int(estimate.dangerous), estimate.confidence))

    def _send_report(self, name: str, values: tuple) -> None:
        """Physical values into raw ones, clamped into the signal's range; None sends its not-available value."""
        codec, flags = self.report_codecs[name]
        raws = []
        for value, layout in zip(values, codec.layouts):
            if value is None:
                raws.append(layout.not_available)
                continue
            value = min(max(float(value), layout.minimum), layout.maximum)
            raws.append(value if layout.is_float else round((value - layout.offset) / layout.scale))
        self._send(codec.frame_id, codec.encode_raw(raws), flags)

    def frame_status(self) -> FrameStatusCounts:
        """The sensor frames rejected so far, as the SensorFrameStatus report carries them."""
        return FrameStatusCounts.tally(self.frames, self.missing_frames)

    def _send_diag(self, t_ns: int, state) -> None:
        detectors = self._diag_detectors
        external = list(state.residual) if state.valid else [math.nan] * JOINTS
        sources = [self.sync.counter, int(t_ns), *external]
        sources.extend([math.nan if d is None else d.value for d in detectors])
        sources.extend([0 if d is None else int(d.above) for d in detectors])
        codec = self.diag_codec
        self._send_diag_frame(codec.frame_id, codec.encode_raw([sources[i] for i in self._diag_order]), FD | BRS)

    def _diag_layout(self) -> list[int]:
        """For each diag signal in codec order, its place in the per-sample source list of `_send_diag`; and the
        detectors in the diag DBC's order (None where the preset runs none)."""
        outputs, flags = diag_signals(CONTRACT), detector_flags(CONTRACT)
        self._diag_detectors = [self.bank.detectors.get(detector) for detector in outputs]
        places = {"DiagSyncCounter": 0, "DiagSampleTime": 1, **{f"TauExt{i + 1}": 2 + i for i in range(JOINTS)}}
        places.update({signal: 2 + JOINTS + k for k, signal in enumerate(outputs.values())})
        places.update({flags[d]: 2 + JOINTS + len(outputs) + k for k, d in enumerate(outputs)})
        return [places[name] for name in self.diag_codec.signal_names]

    def _send(self, frame_id: int, data: bytes, flags: int = 0) -> None:
        self._send_frame(frame_id, data, flags)


def _available(codec, data: bytes, trailer: int = 2) -> list[float]:
    """A frame's data values, NaN where a signal carries its not-available raw value (a sender's dropout); the
    last `trailer` signals (a sensor frame's counter and checksum) left out. One decode: the raws are read only
    when a value equals what the codec itself decodes a not-available raw to."""
    width = len(codec.signal_names) - trailer
    values = codec.decode(data)[:width]
    if _not_available_values(codec).isdisjoint(values):
        return list(values)
    raws = codec.decode_raw(data)
    return [math.nan if raw == na else value
            for raw, value, na in zip(raws[:width], values, codec.not_available[:width])]


_NOT_AVAILABLE: dict[object, frozenset] = {}


def _not_available_values(codec) -> frozenset:
    """The physical values the codec decodes its signals' not-available raws to, once per codec."""
    values = _NOT_AVAILABLE.get(codec)
    if values is None:
        raws = [0 if na is None else na for na in codec.not_available]
        decoded = codec.decode(codec.encode_raw(raws))
        values = _NOT_AVAILABLE[codec] = frozenset(value for na, value in zip(codec.not_available, decoded)
                                                   if na is not None)
    return values


def main(argv: list[str] | None = None) -> int:
    def preset_argument(parser) -> None:
        parser.add_argument("--preset", default="paper2", help="detector preset of contact/presets/arm.toml")

    return run_dut_process("python -m contact.arm", __doc__,
                           lambda stepper, args, config: ArmNode(stepper, None, args.preset, config),
                           preset_argument, argv, contract=lambda config: CONTRACT)


if __name__ == "__main__":
    raise SystemExit(main())
