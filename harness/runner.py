"""The lockstep runner: `run_plan(plan, options) -> Result`, a pure function of its arguments (no globals, picklable
in and out) that campaigns and real-time mode reuse. One step, in integer virtual nanoseconds (DESIGN.md §2):

  t_n       commands delivered before t_n become plant inputs over [t_n, t_n+1] (actuator node)
            the sensor chain turns the plant's outputs at t_n into measured values; the plant-side node publishes
            the frames due, the rig sends SYNC (counter, t_n), the operator its goals
  t_n + φ   the DUT steps (in process, or in its own process: the runner waits for its heartbeat)
            the environment script sets pulse and obstacle inputs; the plant steps to t_n+1

A measurement taken at t_n acts on the plant from t_n+1: one sample of loop delay, as on a real 1 kHz controller.
"""
from __future__ import annotations

import logging
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from buscontract.frames import ERROR
from buscontract.codec import codecs_for
from buscontract.busspec import BusOpenError, parse_bus_spec
from buscontract.contract import load_database
from buscontract.events import EventAssembler
from buscontract.sync import SyncConvention, SyncSender
from harness.bus.faults import BuiltFaults, build_bus_faults
from harness.bus.plant_nodes import ActuatorReceiver, SensorPublisher
from harness.bus.recorder import REALTIME_BLF_CONTAINER, Recorder
from harness.dut_loader import DutLoadError, load_dut_class
from harness.environment import Environment
from harness.instruments.channel import InstrumentError
from harness.interrupts import INTERRUPTS
from harness.metrics import TIMING_METRICS, TIMING_PREFIX
from harness.operator import OperatorNode
from harness.operator_estop import BUTTON
from harness.plan.schema import Plan
from harness.plant import FMUError, Plant, find_fmu
from harness.plant_side import CompiledPlantSide, PythonPlantSide, plant_side_refusal
from harness.rigbus import BusLost, DutConflict, DutError, DutTimeout, ExternalRig, LockstepRig
from harness.safety import SafetySupervisor, WatchdogTrip
from harness.sensors.chain import SensorChain, SensorFault
from harness.step_path import step_path
from harness.traces import DIAG_MESSAGE, TraceRecorder, diag_message_signals

NS_PER_S = 1_000_000_000
log = logging.getLogger(__name__)
PROGRESS_AFTER_S = 5.0


@dataclass(frozen=True)
class RunOptions:
    bus: str = "lockstep"
    seed: int | None = None              # overrides the plan's seed
    dut: str | None = None               # "external" runs against a DUT process on `bus`
    out_dir: str | None = None           # artifacts (CAN log, traces) go to out_dir/<plan name>/
    heartbeat_timeout: float = 5.0       # external DUT: seconds to wait for each heartbeat
    baseline: bool = False               # internal: the no-contact baseline run of a plan
    progress: bool = False               # a progress bar on stderr for runs longer than a few seconds
    log_format: str = "blf"              # the CAN log's suffix: blf, log (candump) or asc
    reference_path: bool = False         # every part of the step in its Python reference (harness.step_path)
    realtime: bool = False               # pace the steps by the wall clock (also a plan's `mode = "realtime"`)
    cpu: int | None = None               # real time: the CPU to pin the run to (None: the last one allowed)


@dataclass
class RunRecord:
    """What a run produced, before scoring: everything the result, the report and golden checks need."""

    plan_name: str
    verdict_error: str | None
    duration: float
    step_count: int
    traces: dict[str, np.ndarray]
    detections: list
    map_entries: dict
    bus: dict[str, float]
    safety: dict[str, float]          # the rig's safety monitor and what the DUT reported of its own checks
    dut_info: dict[str, Any]
    timing: dict[str, Any]            # wall-clock figures, and `path`: where each part of the step ran
    artifacts: dict[str, str] = field(default_factory=dict)
    timing_metrics: dict[str, float] = field(default_factory=dict)   # a real-time run's timing.* measurements
    # the DUT's estimate reports, each stamped with the SYNC time of the step that sent it (buscontract.events)
    forces: list = field(default_factory=list)
    locations: list = field(default_factory=list)
    stiffnesses: list = field(default_factory=list)
    ended: str | None = None          # why the run ended before its duration without an error (a watchdog trip)


def _sensor_faults(plan: Plan) -> list[SensorFault]:
    return [SensorFault(f.signal, f.kind, f.parameters, f.start, f.end, f.name) for f in plan.fault
            if f.signal is not None]


def _bus_faults(plan: Plan, contract: str, seed: int) -> BuiltFaults:
    specs = []
    for fault in plan.fault:
        if fault.signal is not None:
            continue
        spec = {"kind": fault.kind, "start": fault.start, **fault.parameters}
        for key in ("message", "node", "end", "name"):
            if getattr(fault, key) is not None:
                spec[key] = getattr(fault, key)
        specs.append(spec)
    ids = {m.name: m.frame_id for m in load_database(contract).messages}
    return build_bus_faults(specs, ids, None, seed)


def external_bus_spec(spec: str, bus) -> str:
    """The bus spec with CAN FD switched on when the robot's main bus is FD (robot description `[bus]`), so an FD
    robot joins the hub or an interface as FD without the user repeating it."""
    parsed = parse_bus_spec(spec)
    if not bus.fd or parsed.fd or parsed.kind == "lockstep":
        return spec
    options = f"fd=1&data_bitrate={bus.data_bitrate}" if parsed.data_bitrate is None else "fd=1"
    return spec + ("&" if "?" in spec else "?") + options


class RunObserver(Protocol):
    """Watches a run from outside (tests, benchmarks, tools): `built` once the rig stands, `stepped` at the end
    of each step (DUT stepped, plant advanced to t_n+1), with the step's index and start time. Either may be left
    out."""

    def built(self, run: "Run") -> None: ...

    def stepped(self, run: "Run", n: int, t_ns: int) -> None: ...


class WhenBuilt:
    """An observer that calls `function(run)` once the rig stands (benchmarks instrument the built parts)."""

    def __init__(self, function) -> None:
        self.function = function

    def built(self, run: "Run") -> None:
        self.function(run)


class Run:
    """One run of one plan; `execute()` returns its RunRecord. Owns every resource and closes them."""

    def __init__(self, loaded, options: RunOptions, observers: tuple = ()):
        self.loaded = loaded
        self.plan = loaded.plan
        self.options = options
        self.observers = tuple(observers)
        self.seed = self.plan.plan.seed if options.seed is None else options.seed
        self.robot = loaded.robot
        self.contract = loaded.robot.contract
        self.h_ns = round(self.plan.plan.step * NS_PER_S)
        self.phase_ns = round(self.plan.plan.dut_phase * NS_PER_S)
        self.n_steps = round(self.plan.plan.duration * NS_PER_S / self.h_ns)
        self.dut_mode = options.dut or self.plan.dut.node
        self.realtime = options.realtime or self.plan.plan.mode == "realtime"
        self.pacer = None                    # real time: harness.realtime.Pacer
        self.realtime_settings = None
        self.answers = None                  # real time on an external bus: harness.answer_latency.AnswerLatency
        self.artifact_dir = Path(options.out_dir) / self._run_name() if options.out_dir else None
        # Built by _build; a run that fails half-built still closes and records what it got to make.
        self.plant: Plant | None = None
        self.recorder: Recorder | None = None
        self.rig: LockstepRig | ExternalRig | None = None
        self.bus_faults: BuiltFaults | None = None
        self.receiver: ActuatorReceiver | None = None
        self.supervisor: SafetySupervisor | None = None
        self.events = EventAssembler(self.contract)
        self.dut = None
        self.traces: TraceRecorder | None = None
        self.plant_side: PythonPlantSide | CompiledPlantSide | None = None
        self.plant_side_reason = "the run ended before its plant side was built"
        self.instruments: list = []          # harness.instruments.channel: read beside the bus
        self.button = BUTTON                 # the operator's own e-stop (SIGUSR1 presses, SIGUSR2 releases)

    def _run_name(self) -> str:
        return self.plan.plan.name + ("-baseline" if self.options.baseline else "")

    # --- build -----------------------------------------------------------------------------------------------

    def _build(self) -> None:
        plan, robot = self.plan, self.robot
        self.plant = Plant(find_fmu(robot.fmu, plan.plant.fmi), instance_name=f"{robot.fmu}-plant")
        self.parameters = dict(plan.plant.params)
        self.plant.set_parameters(self.parameters)
        self.plant.set_inputs(dict(plan.plant.inputs))
        self.mapping = robot.signal_mapping()
        parameters = {name: self.plant.get(name) for name in self._mode_parameters()}
        self.sensors = SensorChain(robot.sensor_spec(), _sensor_faults(plan), self.seed)
        self.environment = Environment(plan, robot, self.loaded.interface, include_contacts=not self.options.baseline)
        actuator_inputs = sorted({v for m in self.mapping.actuators for v in m.signals.values()})
        self.plant.initialize(0.0)
        outputs = self.plant.names("output")
        self.binding = self.plant.bind(self.environment.input_names + actuator_inputs, outputs)
        self.sensor_sources = [self.binding.output_index[source] for source in self.sensors.sources]
        self.env_sources = [self.binding.output_index[n] for n in self.environment.reaction_names]
        self.measured = [0.0] * len(self.sensor_sources)
        self._build_instruments()
        # the traces exist before the bus and its log: a run stopped while the bus is built still writes both
        self.traces = TraceRecorder(self.n_steps + 1, outputs, self.sensors.channels, diag_message_signals(self.contract))
        self._build_bus(parameters)
        for observer in self.observers:
            getattr(observer, "built", _ignore)(self)

    def _build_instruments(self) -> None:
        if self.plan.instrument:
            from harness.instruments.channel import build_instruments

            self.instruments = build_instruments(self.plan.instrument, self.robot, self.binding.output_index,
                                                 self.seed)

    def _mode_parameters(self) -> list[str]:
        """The plant parameters that pick the active command messages (the mapping's `when` keys)."""
        return sorted({key for m in self.mapping.actuators for key in m.when})

    def _build_bus(self, parameters: dict) -> None:
        self.mode_parameters = parameters
        self.recorder = None
        listeners = []
        if self.artifact_dir is not None:
            self.artifact_dir.mkdir(parents=True, exist_ok=True)
            self.recorder = Recorder(self._can_log(), REALTIME_BLF_CONTAINER if self.realtime else None)
            listeners.append(self.recorder)
        if self.dut_mode == "external":
            from harness.dut_command import dut_command

            if self.realtime:
                listeners.append(self._answer_meter(parameters))
            spec = external_bus_spec(self.options.bus, self.robot.bus)
            self.bus_faults = _bus_faults(self.plan, self.contract, self.seed)   # frame faults only (check_runnable)
            self.rig = ExternalRig(spec, self.contract, listeners, self.options.heartbeat_timeout,
                                   dut_command=dut_command(self.loaded, spec, self.realtime),
                                   faults=self.bus_faults.send)
        else:
            faults = _bus_faults(self.plan, self.contract, self.seed)
            self.bus_faults = faults
            section, bus = self.plan.plan, self.robot.bus
            self.rig = LockstepRig(section.bitrate or bus.bitrate, section.data_bitrate or bus.data_bitrate,
                                   section.exact_stuffing, faults, listeners, with_dut=self.dut_mode != "none",
                                   reference_bus=self.options.reference_path)
        buses = self.rig.buses
        self.publisher = SensorPublisher(buses["plant"], self.mapping, self.sensors.channels, self.measured)
        self.receiver = ActuatorReceiver(buses["plant"], self.mapping, parameters, self.binding.input_names,
                                         self.binding.inputs, self.binding.output_names, self.binding.outputs)
        self.operator = OperatorNode(buses["operator"], self.contract, self.plan.operator, self.plan.safety.estop,
                                     self.button)
        self.supervisor = self._build_supervisor()
        self.sync_convention = SyncConvention.for_robot(self.contract)
        self._heartbeat_id = self.sync_convention.heartbeat.frame_id
        self._last_echo: int | None = None
        self._command_ids = frozenset(self.receiver.command_ids)
        self._last_command_ns = -1                 # when a DUT command was last seen on the bus
        self._resume_by: int | None = None         # after an e-stop's release: a command is due by then
        self.sync = SyncSender(self.sync_convention)
        self.plant_side = self._build_plant_side(buses["sync"])
        diag = diag_message_signals(self.contract)
        self.diag_codec = codecs_for(self.contract, diag=True).get(DIAG_MESSAGE) if diag else None
        self._no_diag = (math.nan,) * len(diag)
        self.diag_row = self._no_diag
        self.dut = self._build_dut()
        if self.rig.external:
            self.rig.join()   # the DUT process announces itself before SYNC 0; its Version is checked

    def _answer_meter(self, parameters: dict):
        """The SYNC → command latency, from the frames as the log stamps them (harness.answer_latency)."""
        from harness.answer_latency import AnswerLatency

        codecs = codecs_for(self.contract)
        ids = [codecs[m.message].frame_id for m in self.mapping.actuators_for(parameters)]
        self.answers = AnswerLatency(SyncConvention.for_robot(self.contract), ids)
        return self.answers

    def _answers(self):
        """The SYNC → command latencies: stamped as the frames came (an external bus), or read back from the CAN log
        of the in-process bus, whose timing model stamped them in virtual time (none without a log)."""
        if self.answers is None:
            from harness.answer_latency import log_answer_latency
            from harness.bus.recorder import read_log

            meter = self._answer_meter(self.mode_parameters)
            if self.artifact_dir is not None and self._can_log().is_file():
                log_answer_latency(read_log(self._can_log()), meter)
        return self.answers

    def _build_supervisor(self) -> SafetySupervisor:
        spec, commands = self.robot.safety, self.receiver.command_inputs()
        guarded = [(limit, commands[limit.signal]) for limit in spec.limits if limit.signal in commands]
        return SafetySupervisor(spec, guarded, self.binding.inputs, self.receiver.safe_values, self.h_ns,
                                watchdog=self.dut_mode != "none", on_watchdog=self.plan.safety.on_watchdog)

    def _build_plant_side(self, sync_bus) -> PythonPlantSide | CompiledPlantSide:
        network = getattr(self.rig, "network", None)
        self.plant_side_reason = plant_side_refusal(network, self.sensors)
        if self.plant_side_reason is None:
            return CompiledPlantSide(network, self.binding, self.receiver, self.sensor_sources, self.sensors,
                                     self.publisher, self.operator.step, self.sync, self.traces)
        return PythonPlantSide(self.receiver, self.binding.outputs, self.sensor_sources, self.sensors, self.publisher,
                               self.operator.step, self.sync, sync_bus, self.traces)

    def _build_dut(self):
        if self.dut_mode in ("none", "external"):
            return None
        cls = load_dut_class(self.dut_mode)
        try:
            return cls(self.rig.dut_bus, self.rig.dut_diag, self.plan.dut.preset,
                       self.robot.node_config(self.dut_mode, self.plan.dut.config))
        except (ValueError, KeyError, TypeError) as error:
            raise DutLoadError(f"{self.loaded.path}: dut.config: {self.dut_mode} refused it: {error}") from None

    # --- the loop --------------------------------------------------------------------------------------------

    def execute(self) -> RunRecord:
        """Build, step, close, record. A signal (SIGINT/SIGTERM) stops only the build and the steps; one that comes
        while the run closes and records waits until the log and the traces are written, and the run is then
        "interrupted" too (harness.interrupts)."""
        with INTERRUPTS.installed() as interrupts, interrupts.shielded():
            started = time.perf_counter()
            step_times = np.zeros(self.n_steps)
            error = ended = None
            try:
                with interrupts.interruptible(), self.button.armed():
                    self._build()
                    self._steps(step_times)
            except KeyboardInterrupt:
                error = "interrupted"
            except WatchdogTrip as trip:       # the plan ends its run at a watchdog trip: judged, not an error
                ended = str(trip)
            except FMUError as failure:
                error = str(failure)
            except (BusLost, DutConflict, BusOpenError, InstrumentError) as failure:   # the hub gone, two DUTs,
                error = str(failure)                                                   # no hub, a mute gauge
            except DutTimeout as failure:
                error = f"DUT timeout: {failure}"
            except DutError as failure:
                error = f"DUT refused: {failure}"
            except DutLoadError:
                raise
            except Exception as failure:  # a DUT that raises ends its run, never the campaign
                error = f"the run failed: {type(failure).__name__}: {failure}"
            finally:
                self._close()
            wall = time.perf_counter() - started
            record = self._record(error, wall, step_times)
            record.ended = ended
            if interrupts.take() and record.verdict_error is None:
                record.verdict_error = "interrupted"     # the signal came after the last step: the record is whole
            return record

    def _steps(self, step_times: np.ndarray) -> None:
        bar = self._progress_bar()
        if self.realtime:
            with self._paced() as wait:
                self._loop(step_times, bar, wait)
        else:
            self._loop(step_times, bar, None)
        if bar is not None:
            bar.close()
        self._record_row(self.n_steps, self.n_steps * self.h_ns, diag=False)

    def _loop(self, step_times: np.ndarray, bar, wait) -> None:
        for n in range(self.n_steps):
            if wait is not None:
                wait(n)
            t0 = time.perf_counter()
            self._step(n)
            step_times[n] = time.perf_counter() - t0
            if bar is not None and n % 1000 == 999:
                bar.update(1000 * self.h_ns / NS_PER_S)

    @contextmanager
    def _paced(self):
        """Real time: the process's real-time settings for the steps, and the wait that starts step n at its
        deadline on the monotonic clock (harness.realtime); the rig receives while it waits, never for the DUT."""
        from buscontract.rtprocess import PIN_LAST, RIG_PRIORITY, RealtimeProcess
        from harness.realtime import Pacer

        self.pacer = pacer = Pacer(self.h_ns, self.n_steps, idle=self.rig.idle)
        with RealtimeProcess(PIN_LAST if self.options.cpu is None else self.options.cpu, RIG_PRIORITY) as settings:
            self.realtime_settings = settings
            pacer.start()
            self.rig.pace(pacer.elapsed_ns)
            for instrument in self.instruments:
                instrument.start()
            yield pacer.wait

    def _progress_bar(self):
        if not self.options.progress or self.plan.plan.duration < PROGRESS_AFTER_S:
            return None
        from tqdm import tqdm

        return tqdm(total=self.plan.plan.duration, unit="s", desc=self._run_name(), leave=False,
                    bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s simulated [{elapsed}]")

    def _step(self, n: int) -> None:
        t_ns = n * self.h_ns
        rig, outputs = self.rig, self.binding.outputs
        rig.advance(t_ns)
        # commands into plant inputs, sensor chain, sensor frames, the operator's, SYNC last
        sync_counter = self.plant_side.step(t_ns)
        rig.advance(t_ns + self.phase_ns)
        if self.dut is not None:
            self.dut.step(t_ns + self.phase_ns)
        rig.wait_for_heartbeat(sync_counter, t_ns + self.phase_ns)
        self._observe(t_ns)
        self.supervisor.step(t_ns, self.operator.estopped)
        self._after_estop(t_ns)
        for instrument in self.instruments:
            instrument.step(t_ns, outputs)
        self._record_row(n, t_ns, diag=True)
        self.environment.write_inputs(t_ns / NS_PER_S, self.binding.inputs)
        self.binding.step(t_ns / NS_PER_S, self.h_ns / NS_PER_S)
        self.environment.observe([outputs[i] for i in self.env_sources])
        for observer in self.observers:
            getattr(observer, "stepped", _ignore)(self, n, t_ns)

    def _observe(self, t_ns: int) -> None:
        diag_id = self.diag_codec.frame_id if self.diag_codec is not None else None
        main, diag = self.rig.observed_frames()
        # Which DUT step sent what is observed now: on the lockstep bus the DUT's frames of step n are delivered
        # when the bus advances into step n + 1; an external DUT's arrive before its heartbeat of this step.
        # In real time nobody waits: what arrived while the rig idled before this step answers the SYNC before it.
        self.events.sent_ns = t_ns if self.rig.external and not self.realtime else max(0, t_ns - self.h_ns)
        for arbitration_id, flags, data in main:
            if not flags & ERROR:
                if arbitration_id == self._heartbeat_id:
                    self._heartbeat(data)
                elif arbitration_id in self._command_ids:
                    self._last_command_ns = t_ns
                self.events.feed(arbitration_id, data)
        for arbitration_id, flags, data in diag:
            if flags & ERROR:
                continue
            if arbitration_id == diag_id:
                self.diag_row = list(self.diag_codec.decode(data))
            else:
                self.events.feed(arbitration_id, data)

    def _after_estop(self, t_ns: int) -> None:
        """While the rig's e-stop holds the plant a DUT that stops commanding obeys it (no command timeout counted).
        One that does not command again within the timeout after the release keeps its safe stop latched, as many
        controllers do until they are reset: counted apart (`safety.silent_after_estop`), the plant held meanwhile."""
        receiver, pressed = self.receiver, self.operator.estopped
        if receiver.excused and not pressed:
            self._resume_by = t_ns + receiver.timeout_ns
        receiver.excused = pressed
        if self._resume_by is not None and self._last_command_ns >= self._resume_by - receiver.timeout_ns:
            self._resume_by = None
        elif self._resume_by is not None and t_ns >= self._resume_by:
            self._resume_by = None
            self.supervisor.counts.silent_after_estop += 1
            log.warning("t=%.6f s: no DUT command since the e-stop was released: its safe stop stays latched",
                        t_ns / 1e9)

    def _heartbeat(self, data: bytes) -> None:
        """A heartbeat feeds the watchdog when it is ready and its SYNC echo moved on (a frozen one does not)."""
        heartbeat = self.sync_convention.decode_heartbeat(data)
        if heartbeat.ready and heartbeat.sync_counter != self._last_echo:
            self._last_echo = heartbeat.sync_counter
            self.supervisor.heartbeat()

    def _record_row(self, n: int, t_ns: int, diag: bool) -> None:
        self.plant_side.record_row(n, t_ns / NS_PER_S, self.diag_row if diag else None)
        self.diag_row = self._no_diag

    def _can_log(self) -> Path:
        return self.artifact_dir / f"can.{self.options.log_format}"

    def _close(self) -> None:
        """Close whatever the build got to make (a run can fail half-built): bus, log, plant."""
        for resource in (*self.instruments, self.rig, self.recorder, self.plant):
            if resource is not None:
                resource.close()

    # --- the record ------------------------------------------------------------------------------------------

    def _record(self, error: str | None, wall: float, step_times: np.ndarray) -> RunRecord:
        if self.plant_side is not None:
            self.traces.note_rows(self.plant_side.rows)
        traces = self.traces.columns() if self.traces is not None else {}
        if traces and self.instruments:
            from harness.instruments.channel import trace_columns

            traces.update(trace_columns(self.instruments, len(traces["time"]), self.h_ns))
        steps_done = int(np.count_nonzero(step_times))
        simulated = steps_done * self.h_ns / NS_PER_S
        timing = {"wall_time": wall, "simulated_time": simulated,
                  # how the CAN log orders the rig's frames (harness.replay): the lockstep wire's, or send order
                  "log_order": "send" if self.dut_mode == "external" else "wire",
                  "realtime_factor": simulated / wall if wall > 0 else math.nan,
                  "step_mean": float(np.mean(step_times[:steps_done])) if steps_done else math.nan,
                  "step_p50": float(np.percentile(step_times[:steps_done], 50)) if steps_done else math.nan,
                  "step_p99": float(np.percentile(step_times[:steps_done], 99)) if steps_done else math.nan,
                  "path": step_path(lockstep=self.dut_mode != "external", exact_stuffing=self.plan.plan.exact_stuffing,
                                    log_format=self.options.log_format if self.artifact_dir is not None else None,
                                    python_bus_reason=getattr(self.rig, "python_bus_reason", None),
                                    python_plant_side_reason=self.plant_side_reason)}
        timing_metrics = self._realtime_timing(timing)
        artifacts = {}
        if self.artifact_dir is not None and traces:
            from harness.traces import write_table

            write_table(traces, self.artifact_dir / "traces.parquet")
            artifacts = {"can_log": str(self._can_log()),
                         "traces": str(self.artifact_dir / "traces.parquet")}
            if self.loaded.text:     # the plan as it ran (a campaign's resolved one): what `harness sweep` re-reads
                plan_file = self.artifact_dir / ("plan.json" if self.loaded.text.lstrip().startswith("{") else "plan.toml")
                plan_file.write_text(self.loaded.text)
                artifacts["plan"] = str(plan_file)
        return RunRecord(self.plan.plan.name, error, self.plan.plan.duration, steps_done, traces,
                         self._detections(), dict(self.events.map),
                         self._bus_stats(), {**self._safety(), **self._dut_reports()}, self._dut_info(), timing,
                         artifacts, timing_metrics, list(self.events.forces), list(self.events.locations),
                         list(self.events.stiffnesses))

    def _realtime_timing(self, timing: dict[str, Any]) -> dict[str, float]:
        """A real-time run's pacing and the DUT's answers into `timing`; the timing.* measurements."""
        if self.pacer is None:
            return {}
        pacing = self.pacer.summary()
        answers = self._answers().summary() if self.dut_mode != "none" else {}
        settings = self.realtime_settings.as_dict() if self.realtime_settings is not None else {}
        source = ("the wire (frames as stamped on arrival)" if self.rig is not None and self.rig.external else
                  "the in-process bus's timing model (virtual time)")
        timing.update(mode="realtime", realtime=settings, **pacing, **answers,
                      **({"sync_command_latency_from": source} if answers else {}))
        figures = {**pacing, **answers}
        return {f"{TIMING_PREFIX}{name}": float(value) for name, value in figures.items()
                if f"{TIMING_PREFIX}{name}" in TIMING_METRICS}

    def _detections(self):
        from harness.scoring import Detection

        return [Detection(e.time_ns / NS_PER_S, e.detector, e.magnitude, e.direction) for e in self.events.events]

    def _bus_stats(self) -> dict[str, float]:
        rig = self.rig
        faults = self.bus_faults.all if self.bus_faults is not None else []
        lost = sum(f.counts.get(k, 0) for f in faults for k in ("dropped", "silenced"))
        if not isinstance(rig, LockstepRig):      # an external bus: no timing model, only what the faults took
            return {"bus.frames_lost": float(lost)} if rig is not None else {}
        stats = rig.network.stats
        mean, peak = stats.load(self.n_steps * self.h_ns)
        return {"bus.load_mean": mean, "bus.load_max": peak, "bus.error_frames": float(stats.error_frames),
                "bus.frames_lost": float(lost), "bus.frames": float(stats.frames)}

    def _safety(self) -> dict[str, float]:
        receiver = self.receiver
        if receiver is None:
            return {}
        out = {"safety.command_timeouts": float(receiver.command_timeouts),
               "bus.rejected_commands": float(sum(receiver.rejected.values()))}
        if self.supervisor is not None:
            out.update(self.supervisor.counts.as_metrics(self.supervisor.watchdog, self.h_ns / NS_PER_S))
        return out

    def _dut_reports(self) -> dict[str, float]:
        """The DUT's last SensorFrameStatus report on the bus (its own E2E verdicts), if it sent one."""
        status = self.events.frame_status
        if status is None:
            return {}
        return {"dut.frames_missing": float(status.missing), "dut.frames_frozen": float(status.frozen),
                "dut.frames_corrupted": float(status.corrupted),
                "dut.frames_wrong_length": float(status.wrong_length)}

    def _dut_info(self) -> dict[str, Any]:
        dut = self.dut
        info: dict[str, Any] = {"node": self.dut_mode, "preset": self.plan.dut.preset}
        if dut is not None:
            info["version"] = ".".join(str(v) for v in getattr(dut, "version", ()))
            contract = getattr(dut, "contract_version", None)
            if contract:
                info["contract"] = ".".join(str(v) for v in contract)
            thresholds = getattr(dut, "thresholds", None)
            if thresholds:
                info["thresholds"] = dict(thresholds)
        announced = getattr(self.rig, "dut_version", None)         # an external rig reads the DUT's Version
        if announced is not None:   # an external DUT: what its Version frame said when it joined
            info["version"] = announced.software_text
            if announced.contract_text is not None:
                info["contract"] = announced.contract_text
        return info


def _ignore(*args) -> None:
    """An observer's missing callback."""


def execute_plan(loaded, options: RunOptions) -> RunRecord:
    return Run(loaded, options).execute()


def check_runnable(loaded, options: RunOptions) -> None:
    """What only the run options can rule out (ValueError: bad input). An external DUT joins once: it could not
    be told to start again for a plan's no-contact baseline run."""
    external = (options.dut or loaded.plan.dut.node) == "external"
    if loaded.plan.plan.baseline and external:
        raise ValueError(f"{loaded.path}: plan.baseline: a baseline run needs an in-process DUT, not an external one")
    if external:
        from harness.bus.faults import HUB_FAULT_KINDS

        for i, fault in enumerate(loaded.plan.fault):
            if fault.signal is None and fault.kind not in HUB_FAULT_KINDS:
                raise ValueError(f"{loaded.path}: fault[{i}].kind: a {fault.kind} fault needs the lockstep bus's "
                                 f"timing model; on an external bus the rig can {', '.join(HUB_FAULT_KINDS)}")


def run_plan(loaded, options: RunOptions = RunOptions()):
    """Run a plan (and its no-contact baseline when it asks for one), score it, write its outputs; the Result."""
    from harness.result import build_result

    check_runnable(loaded, options)
    record = execute_plan(loaded, options)
    baseline = None
    if loaded.plan.plan.baseline and record.verdict_error is None and not INTERRUPTS.received:
        baseline = execute_plan(loaded, replace(options, baseline=True))
        if baseline.verdict_error is not None:   # an interrupted (or failed) baseline: the report goes without it
            baseline = None
    return build_result(loaded, options, record, baseline)
