"""Loading a plan: TOML -> the schema -> checks against the plant FMU (its parameters, by the FMU itself), the
sensor file, the bus contract, the fault kinds, the DUT node, the golden file, the metric names and the memory the
traces need. Everything a run needs is checked here: every problem is one PlanError naming the file, the key and
the reason (the CLI exits 2 on it)."""
from __future__ import annotations

import functools
import hashlib
import os
import stat
import tomllib
from pathlib import Path

from pydantic import ValidationError

from harness.obstacles import OBSTACLE_KINDS

from buscontract.contract import ContractError, load_database
from buscontract.goals import GoalError, goal_messages
from harness import rigbus
from harness.bus.faults import BUS_FAULT_KINDS
from harness.bus.mapping import MappingError, load_mapping
from harness.environment import obstacle_models, pulse_site, slots_needed
from harness.obstacles.plate import PlateImpact
from harness.metrics import TIMING_PREFIX, MetricSources, available_metrics, metric_sources
from harness.plan.fields import key_text
from harness.plan.loaded import LoadedPlan
from harness.plan.schema import Plan
from harness.parameters import ParameterError
from harness.plant import FMUError, Plant, PlantConfigError, find_fmu, read_variables
from harness.plant_interface import InterfaceError, PlantInterface, read_interface
from harness.robot import Robot, RobotError, find_robot
from harness.sensors.chain import SensorSpecError, load_sensor_spec
from harness.sensors.kinds import SENSOR_KINDS

RIG_NODES = (*rigbus.RIG_NODES, "dut")   # every node a bus fault may name
MAX_PLAN_BYTES = 1 << 20                 # a plan is a short text file
MAX_NESTING = 16                         # tables and arrays inside each other
TRACE_MEMORY_LIMIT = 4 << 30             # bytes the traces of one run may take (rows × columns × 8)


class PlanError(ValueError):
    """A plan the rig cannot run; str() is one line: `file: key: reason` (line breaks in it are escaped)."""

    def __init__(self, message: str):
        super().__init__(message.replace("\r", "\\r").replace("\n", "\\n"))


def load_plan(path: str | Path, golden_must_exist: bool = True) -> LoadedPlan:
    """The plan in the TOML file `path`, checked. `golden_must_exist=False` is for `harness golden update`, which
    writes the golden file."""
    path = Path(path)
    raw = _read_plan_file(path)
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise PlanError(f"{path}: not valid TOML: {error}") from None
    except RecursionError:
        raise PlanError(f"{path}: not valid TOML: tables and arrays nested too deep (at most {MAX_NESTING})") from None
    plan, robot, interface = parse_plan(data, str(path), golden_must_exist)
    return LoadedPlan(plan, str(path), hashlib.sha256(raw).hexdigest(), raw.decode("utf-8"), robot, interface)


def _read_plan_file(path: Path) -> bytes:
    """The bytes of a plan file: a regular file (never a FIFO or a device, which would block or never end) of at
    most MAX_PLAN_BYTES."""
    try:
        info = os.stat(path)
    except OSError as error:
        raise PlanError(f"{path}: cannot read the plan: {error.strerror or error}") from None
    if not stat.S_ISREG(info.st_mode):
        raise PlanError(f"{path}: cannot read the plan: not a regular file")
    if info.st_size > MAX_PLAN_BYTES:
        raise PlanError(f"{path}: cannot read the plan: {info.st_size} bytes, more than a plan's "
                        f"{MAX_PLAN_BYTES} bytes")
    try:
        with open(path, "rb") as file:
            raw = file.read(MAX_PLAN_BYTES + 1)
    except OSError as error:
        raise PlanError(f"{path}: cannot read the plan: {error.strerror or error}") from None
    if len(raw) > MAX_PLAN_BYTES:
        raise PlanError(f"{path}: cannot read the plan: more than a plan's {MAX_PLAN_BYTES} bytes")
    return raw


def load_plan_data(data: dict, source: str, text: str = "", golden_must_exist: bool = True) -> LoadedPlan:
    """A plan from already-parsed TOML data (tests and tools that build plans in code)."""
    plan, robot, interface = parse_plan(data, source, golden_must_exist)
    return LoadedPlan(plan, source, hashlib.sha256(text.encode()).hexdigest(), text, robot, interface)


def parse_plan(data: dict, source: str, golden_must_exist: bool = True) -> tuple[Plan, Robot, PlantInterface]:
    deep = _too_deep(data)
    if deep is not None:
        raise PlanError(f"{source}: {deep}: tables and arrays nested too deep (at most {MAX_NESTING})")
    try:
        plan = Plan.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        raise PlanError(f"{source}: {_location(first['loc'])}: {_reason(first)}") from None
    robot, interface = check_plan(plan, source, golden_must_exist)
    return plan, robot, interface


def _too_deep(data: object) -> str | None:
    """The key of the first value nested deeper than MAX_NESTING, else None (without recursion)."""
    stack: list[tuple[str, object, int]] = [("", data, 0)]
    while stack:
        where, item, depth = stack.pop()
        if depth > MAX_NESTING:
            return where or "(top level)"
        if isinstance(item, dict):
            stack.extend((f"{where}.{key_text(key)}" if where else key_text(key), value, depth + 1)
                         for key, value in item.items())
        elif isinstance(item, list):
            stack.extend((f"{where}[{i}]", value, depth + 1) for i, value in enumerate(item))
    return None


def validation_text(error: ValidationError) -> str:
    """`key: reason` of a pydantic error's first problem, as a plan error shows it (campaign files use it too)."""
    first = error.errors()[0]
    return f"{_location(first['loc'])}: {_reason(first)}"


def _location(loc: tuple) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts[-1] = f"{parts[-1]}[{item}]" if parts else f"[{item}]"
        elif item in ("pulse", "plate", *OBSTACLE_KINDS, "function-after", "function-before", "unknown", *_TYPE_TAGS):
            continue  # pydantic's union/validator tags, not keys of the plan
        else:
            parts.append(key_text(item))
    return ".".join(parts) or "(top level)"


_TYPE_TAGS = ("float", "int", "str", "bool", "list[float]", "list[list[float]]", "constrained-float")


def _reason(error: dict) -> str:
    kind, message = error["type"], error["msg"]
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "required key is missing"
    if kind == "union_tag_invalid":
        return f"kind {error.get('input', {}).get('kind')!r} is not one of {error['ctx']['expected_tags']}"
    if kind in ("finite_number", "float_type", "int_type", "string_type", "bool_type", "list_type", "dict_type",
                "model_type", "literal_error") or kind.startswith(("greater", "less")):
        return f"{message} (got {_shown(error.get('input'))})"
    return message.removeprefix("Value error, ")


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def check_plan(plan: Plan, source: str, golden_must_exist: bool = True) -> tuple[Robot, PlantInterface]:
    """The checks the schema alone cannot make: against the robot's description, its FMU (interface, and the
    parameters by initialising it), its bus contract, mapping and sensors, the fault kinds, the DUT node, the
    golden file, the traces' memory and the metrics something can produce. Returns the robot and its interface."""

    def fail(key: str, reason: str) -> None:
        raise PlanError(f"{source}: {key}: {reason}")

    try:
        robot = find_robot(plan.plan.plant)
        database = load_database(robot.contract)
        mapping = load_mapping(robot.name, robot.mapping, robot.contract)
        sensor_spec = load_sensor_spec(robot.name, robot.sensors)
        channels = sensor_spec.channels
    except (RobotError, ContractError, MappingError, SensorSpecError) as error:
        fail("plan.plant", str(error))
    try:
        fmu = find_fmu(robot.fmu, plan.plant.fmi)
        variables = read_variables(fmu)
        interface = read_interface(variables, fmu.name)
    except (FileNotFoundError, PlantConfigError, InterfaceError) as error:
        fail("plan.plant", str(error))
    if len(robot.sites) != interface.sites:
        fail("plan.plant", f"{robot.source}: sites names {len(robot.sites)} contact site(s), the {fmu.name} FMU has "
                           f"{interface.sites}")
    outputs = {name for name, spec in variables.items() if spec.causality == "output"}
    for name, channel in channels.items():
        if channel.source not in outputs:
            fail("plan.plant", f"{sensor_spec.source}: channel.{name}: {channel.source!r} is not an output of the "
                               f"{fmu.stem} FMU (a channel measures the output of its name, or its `source`)")
    _check_params(plan, variables, fmu.stem, fail)
    _check_memory(plan, variables, channels, robot, fail)
    _check_operator(plan, robot, fail)
    _check_impacts(plan, robot, interface, fail)
    _check_obstacles(plan, robot, interface, fail)
    _check_input_ranges(plan, robot, variables, fmu.stem, fail)
    _check_faults(plan, robot, channels, {m.name for m in database.messages}, fail)
    sources = metric_sources(plan, robot, plan.dut.node != "none", bool(mapping.actuators))
    _check_expectations(plan, sources, fail)
    _check_golden(plan, source, variables, channels, robot, golden_must_exist, fail)
    _check_start_inputs(plan, variables, mapping, fmu.stem, fail)
    _check_safety(plan, robot, mapping, fail)
    _check_instruments(plan, robot, fail)
    _check_plant(fmu, plan.plant.params, plan.plant.inputs, plan.plan.step, fail)
    _check_dut(plan, robot, fail)
    return robot, interface


def _check_safety(plan: Plan, robot: Robot, mapping, fail) -> None:
    """The robot's command limits name command signals; the plan's e-stops need an e-stop goal to send."""
    signals = {signal for message in mapping.actuators for signal in message.signals}
    for limit in robot.safety.limits:
        if limit.signal not in signals:
            fail("plan.plant", f"{robot.source}: safety.limits.{limit.signal}: not a signal of any command message "
                               f"({', '.join(sorted(signals)) or 'none'})")
    if plan.safety.estop and "estop" not in goal_messages(robot.contract):
        fail("safety.estop", f"the {robot.name} bus contract has no e-stop goal to send")


def _check_instruments(plan: Plan, robot: Robot, fail) -> None:
    from harness.instruments.channel import INSTRUMENT_KINDS

    names = set()
    for i, entry in enumerate(plan.instrument):
        if entry.kind not in INSTRUMENT_KINDS:
            fail(f"instrument[{i}].kind", f"{entry.kind!r} is not an instrument kind ({', '.join(INSTRUMENT_KINDS)})")
        if entry.name in names:
            fail(f"instrument[{i}].name", f"{entry.name!r} names another instrument too")
        names.add(entry.name)
        if entry.site is not None and entry.site not in robot.sites:
            fail(f"instrument[{i}].site", f"{entry.site!r} is not a contact site of the {robot.name} "
                                          f"({', '.join(robot.sites)})")
    if sum(entry.kind == "force_gauge" for entry in plan.instrument) > 1:
        fail("instrument", "one force gauge a plan: its readings are what `gauge.*` measures")


def _check_params(plan: Plan, variables: dict, fmu: str, fail) -> None:
    for name, value in plan.plant.params.items():
        spec = variables.get(name)
        if spec is None:
            fail(f"plant.params.{name}", "the plant FMU has no such parameter")
        if spec.causality != "parameter":
            fail(f"plant.params.{name}", f"is an {spec.causality}, not a parameter (the rig drives inputs)")
        _within(spec, value, f"plant.params.{name}", fmu, fail)


def _check_start_inputs(plan: Plan, variables: dict, mapping, fmu: str, fail) -> None:
    commanded = {v for m in mapping.actuators for v in m.signals.values()}
    for name, value in plan.plant.inputs.items():
        if name not in commanded:
            fail(f"plant.inputs.{name}", f"is not an input the DUT commands (the mapping's: "
                                         f"{', '.join(sorted(commanded)) or 'none'})")
        _within(variables[name], value, f"plant.inputs.{name}", fmu, fail)


def _within(spec, value: float, key: str, fmu: str, fail) -> None:
    if spec.outside(value):
        fail(key, f"{value:g} is outside the range {spec.range_text()} that the {fmu} FMU declares for {spec.name}")


def _check_input_ranges(plan: Plan, robot: Robot, variables: dict, fmu: str, fail) -> None:
    """What the plan scripts into the plant's inputs (pulses, obstacle constants) against the ranges the FMU declares
    for them: a force or stiffness the model cannot integrate is refused here, not found mid-run."""
    for i, impact in enumerate(plan.impact):
        if impact.kind == "pulse":
            site = pulse_site(impact, robot)
            _within(variables[f"pulse_{site}_peak"], impact.peak_force, f"impact[{i}].peak_force", fmu, fail)
            _within(variables[f"pulse_{site}_duration"], impact.duration, f"impact[{i}].duration", fmu, fail)
    keys = [f"obstacle[{i}]" for i in range(len(plan.obstacle))]
    keys += [f"impact[{i}]" for i, impact in enumerate(plan.impact) if isinstance(impact, PlateImpact)]
    for key, model in zip(keys, obstacle_models(plan)):
        needs = type(model).needs(model.spec)
        named = getattr(model.spec, "material", None) is not None
        for prefix, used in (("obstacle", needs.half_spaces), ("sphere", needs.spheres)):
            if used:
                for field in ("stiffness", "damping", "stiffening"):
                    _within(variables[f"{prefix}_1_{field}"], getattr(model, field),
                            f"{key}.{'material' if named else field}", fmu, fail)


def _check_plant(fmu: Path, params: dict[str, float], inputs: dict[str, float], step: float, fail) -> None:
    """The FMU judges its own parameters (and start inputs): instantiated, set, initialised and stepped once."""
    refusal = _plant_refusal(str(fmu), fmu.stat().st_mtime_ns, tuple(sorted(params.items())),
                             tuple(sorted(inputs.items())), step)
    if refusal is not None:
        fail("plant.inputs" if inputs and not params else "plant.params", refusal)


@functools.lru_cache(maxsize=256)
def _plant_refusal(fmu: str, mtime_ns: int, params: tuple[tuple[str, float], ...],
                   inputs: tuple[tuple[str, float], ...], step: float) -> str | None:
    """Why the FMU refuses these parameters (in its own words, from its log), or None. Its first step, from its
    start values, is part of the check: parameters it takes but cannot integrate (its state is non-finite at once)
    are bad input too, not a run that ends in error."""
    try:
        plant = Plant(fmu, instance_name="plan-check")
    except Exception as error:  # fmpy's own errors while loading the binary
        return f"the plant FMU {fmu} cannot be instantiated: {error}"
    stage = "refuses them"
    try:
        plant.set_parameters(dict(params))
        plant.set_inputs(dict(inputs))
        plant.initialize(0.0)
        stage = "fails its first step with them"
        plant.do_step(0.0, step)
    except (FMUError, PlantConfigError) as error:
        said = plant.messages[-1].split("] ", 1)[-1] if plant.messages else str(error)
        return f"the {plant.model_name} FMU {stage}: {said}"
    finally:
        plant.close()
    return None


def _check_memory(plan: Plan, variables: dict, channels, robot: Robot, fail) -> None:
    """The run's traces are preallocated: rows (steps + 1) × columns × 8 bytes (and as much again for a
    baseline run) must stay under TRACE_MEMORY_LIMIT."""
    from harness.traces import trace_columns

    section = plan.plan
    rows = round(section.duration / section.step) + 1
    columns = len(trace_columns(variables, channels, robot.contract)) + 1     # and the step times
    need = rows * columns * 8 * (2 if section.baseline else 1)
    if need > TRACE_MEMORY_LIMIT:
        fail("plan.duration", f"duration/step = {section.duration:g}/{section.step:g} s gives traces of "
                              f"{need / 2**30:.3g} GiB ({rows} rows × {columns} columns × 8 bytes"
                              f"{' × 2 runs' if section.baseline else ''}), more than the "
                              f"{TRACE_MEMORY_LIMIT / 2**30:g} GiB limit: shorten plan.duration or lengthen plan.step")


def _check_operator(plan: Plan, robot: Robot, fail) -> None:
    goals = goal_messages(robot.contract)
    operator = plan.operator
    if operator.goal not in goals:
        fail("operator.goal", f"{operator.goal!r} is not a goal of the {robot.name} ({', '.join(goals)})")
    if operator.at >= plan.plan.duration:
        fail("operator.at", f"{operator.at} is not inside the run (duration {plan.plan.duration})")
    goal = goals[operator.goal]
    try:
        if goal.streamed:
            if operator.parameters:
                fail(f"operator.{next(iter(operator.parameters))}", f"goal {operator.goal!r} is streamed: give "
                                                                    f"its values as setpoints")
            if operator.setpoints is None:
                fail("operator.setpoints", f"goal {operator.goal!r} is streamed and needs setpoints")
            for row in operator.setpoints:
                goal.data_values(goal.row_values(row[1:]))
        else:
            if operator.setpoints is not None:
                fail("operator.setpoints", f"goal {operator.goal!r} is sent once; setpoints are for a streamed goal")
            goal.data_values(operator.parameters)
        if operator.tap is not None:
            if "tap" not in goals:
                fail("operator.tap", f"the {robot.name} has no tap goal")
            goals["tap"].data_values(operator.tap)
    except GoalError as error:
        key = "operator.tap" if operator.tap is not None and str(error).startswith("goal 'tap'") \
            and operator.goal != "tap" else "operator"
        fail(key, str(error))


def _check_impacts(plan: Plan, robot: Robot, interface: PlantInterface, fail) -> None:
    duration = plan.plan.duration
    for i, impact in enumerate(plan.impact):
        if impact.kind == "pulse":
            if impact.where is not None and impact.where not in robot.sites:
                fail(f"impact[{i}].where", f"{impact.where!r} is not a contact site of the {robot.name} "
                                           f"({', '.join(robot.sites)})")
            if pulse_site(impact, robot) > interface.pulses.count:
                fail(f"impact[{i}].where", f"the {robot.name} FMU takes no force pulse at "
                                           f"{impact.where or robot.default_site!r}")
            if impact.t + impact.duration > duration:
                fail(f"impact[{i}].t", f"the pulse [{impact.t}, {impact.t + impact.duration}] s ends after the run "
                                       f"({duration} s)")
        elif impact.path[-1][0] > duration:
            fail(f"impact[{i}].path", f"the path runs to {impact.path[-1][0]} s, after the run ({duration} s)")
    pulses = sorted((pulse_site(imp, robot), imp.t, imp.t + imp.duration, i) for i, imp in enumerate(plan.impact)
                    if imp.kind == "pulse")
    for (site1, s1, e1, i1), (site2, s2, _, i2) in zip(pulses, pulses[1:]):
        if site1 == site2 and s2 < e1:
            fail(f"impact[{i2}].t", f"overlaps impact[{i1}]: a site takes one force pulse at a time")


def _check_obstacles(plan: Plan, robot: Robot, interface: PlantInterface, fail) -> None:
    needed = slots_needed(plan)
    for what, need, have in (("half-space", needed.half_spaces, interface.half_spaces.count),
                             ("sphere", needed.spheres, interface.spheres.count)):
        if need > have:
            fail("obstacle", f"the plan needs {need} {what} slots (obstacles and plates), the {robot.name} FMU "
                             f"has {have}")


def _check_faults(plan: Plan, robot: Robot, channels, messages: set[str], fail) -> None:
    for i, fault in enumerate(plan.fault):
        key = f"fault[{i}]"
        if fault.end is not None and fault.end > plan.plan.duration:
            fail(f"{key}.end", f"{fault.end} is after the end of the run ({plan.plan.duration})")
        if fault.signal is not None:
            if fault.signal not in channels:
                fail(f"{key}.signal", f"{fault.signal!r} is not a measured signal of the {robot.name} "
                                      f"({', '.join(channels)})")
            if fault.kind not in SENSOR_KINDS:
                fail(f"{key}.kind", f"{fault.kind!r} is not a sensor-fault kind ({', '.join(sorted(SENSOR_KINDS))})")
            kind = SENSOR_KINDS[fault.kind]
        else:
            if fault.kind not in BUS_FAULT_KINDS:
                fail(f"{key}.kind", f"{fault.kind!r} is not a bus-fault kind ({', '.join(sorted(BUS_FAULT_KINDS))})")
            kind = BUS_FAULT_KINDS[fault.kind]
            target = "message" if fault.message is not None else "node"
            if target not in kind.targets:
                fail(f"{key}.{target}", f"a {fault.kind} fault names its {' or '.join(kind.targets)}, not a {target}")
            if fault.message is not None and fault.message not in messages:
                fail(f"{key}.message", f"{fault.message!r} is not a message of the {robot.name} bus contract")
            if fault.node is not None and not kind.adds_node and fault.node not in RIG_NODES:
                fail(f"{key}.node", f"{fault.node!r} is not a node on the bus ({', '.join(RIG_NODES)})")
        try:
            kind.check_parameters(fault.given)
        except ParameterError as error:
            fail(f"{key}.{error.parameter}", error.detail)


def _check_expectations(plan: Plan, sources: MetricSources, fail) -> None:
    available = available_metrics(sources)
    for i, expectation in enumerate(plan.expect):
        metric = expectation.metric
        if metric.startswith(TIMING_PREFIX) and not sources.realtime:
            fail(f"expect[{i}].metric", f"{metric!r} is a wall-clock figure: only a real-time plan (plan.mode = "
                                        f"\"realtime\") may expect it; a lockstep plan reports it (no timed asserts)")
        if metric.startswith("golden.") and plan.golden is None:
            fail(f"expect[{i}].metric", "golden.max_deviation needs a [golden] section")
        if metric not in available:
            fail(f"expect[{i}].metric", f"no producer computes {metric!r} for this plant, contract and DUT")


def _check_golden(plan: Plan, source: str, variables: dict, channels, robot: Robot, must_exist: bool,
                  fail) -> None:
    if plan.golden is None:
        return
    from harness.golden import golden_path
    from harness.traces import trace_columns

    known = trace_columns(variables, channels, robot.contract)
    for signal in plan.golden.signals:
        if signal not in known:
            fail("golden.signals", f"{signal!r} is not a trace column (truth.<output>, measured.<channel>, "
                                   f"diag.<signal>)")
    for signal in plan.golden.tolerance:
        if signal not in plan.golden.signals:
            fail(f"golden.tolerance.{key_text(signal)}", "not one of golden.signals")
    path = golden_path(plan.golden, source)     # a relative trace: beside the plan (harness.golden)
    if must_exist and not path.is_file():
        fail("golden.trace", f"no golden file {str(path)!r} (write it with `harness golden update PLAN`)")


def _check_dut(plan: Plan, robot: Robot, fail) -> None:
    """The DUT node must import (the one place the rig imports production code: by the path the plan names), be a
    node class, and take the plan's preset and config (over the robot's `dut_config`) when it is built."""
    if plan.dut.node in ("none", "external"):
        return
    from harness.dut_loader import DutLoadError, check_node

    try:
        check_node(plan.dut.node, plan.dut.preset, robot.node_config(plan.dut.node, plan.dut.config))
    except DutLoadError as error:
        key, _, reason = str(error).partition(": ")
        fail(key, reason)
