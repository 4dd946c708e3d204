"""Loading a plan: TOML -> the schema -> checks against the plant FMU, the sensor file, the bus contract and the
metric names. Every problem is one PlanError naming the file, the key and the reason (the CLI exits 2 on it)."""
from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path

from pydantic import ValidationError

from harness.obstacles import OBSTACLE_KINDS

from buscontract.contract import ContractError, load_database
from buscontract.events import detector_ids
from buscontract.goals import GoalError, goal_messages
from harness.bus.faults import BUS_FAULT_KINDS
from harness.bus.mapping import MappingError, load_mapping
from harness.environment import pulse_site, slots_needed
from harness.metrics import TIMING_PREFIX, MetricSources, available_metrics
from harness.plan.loaded import LoadedPlan
from harness.plan.schema import Plan, PulseImpact
from harness.plant import PlantConfigError, find_fmu, read_variables
from harness.plant_interface import InterfaceError, PlantInterface, read_interface
from harness.robot import Robot, RobotError, find_robot
from harness.sensors.chain import SensorSpecError, load_sensor_spec
from harness.sensors.kinds import SENSOR_KINDS

RIG_NODES = ("plant", "operator", "sync", "dut")   # every node a bus fault may name


class PlanError(ValueError):
    """A plan the rig cannot run; str() is one line: `file: key: reason`."""




def load_plan(path: str | Path) -> LoadedPlan:
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise PlanError(f"{path}: cannot read the plan: {error.strerror or error}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise PlanError(f"{path}: not valid TOML: {error}") from None
    plan, robot, interface = parse_plan(data, str(path))
    return LoadedPlan(plan, str(path), hashlib.sha256(raw).hexdigest(), raw.decode("utf-8"), robot, interface)


def load_plan_data(data: dict, source: str, text: str = "") -> LoadedPlan:
    """A plan from already-parsed TOML data (tests and tools that build plans in code)."""
    plan, robot, interface = parse_plan(data, source)
    return LoadedPlan(plan, source, hashlib.sha256(text.encode()).hexdigest(), text, robot, interface)


def parse_plan(data: dict, source: str) -> tuple[Plan, Robot, PlantInterface]:
    try:
        plan = Plan.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        raise PlanError(f"{source}: {_location(first['loc'])}: {_reason(first)}") from None
    robot, interface = check_plan(plan, source)
    return plan, robot, interface


def _location(loc: tuple) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts[-1] = f"{parts[-1]}[{item}]" if parts else f"[{item}]"
        elif item in ("pulse", "plate", *OBSTACLE_KINDS, "function-after", "function-before", "unknown"):
            continue  # pydantic's union/validator tags, not keys of the plan
        else:
            parts.append(str(item))
    return ".".join(parts) or "(top level)"


def _reason(error: dict) -> str:
    kind, message = error["type"], error["msg"]
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "required key is missing"
    if kind == "union_tag_invalid":
        return f"kind {error.get('input', {}).get('kind')!r} is not one of {error['ctx']['expected_tags']}"
    return message.removeprefix("Value error, ")


def check_plan(plan: Plan, source: str) -> tuple[Robot, PlantInterface]:
    """The checks the schema alone cannot make: against the robot's description, its FMU's interface, its bus
    contract, mapping and sensors, and the metrics something can produce. Returns the robot and its interface."""

    def fail(key: str, reason: str) -> None:
        raise PlanError(f"{source}: {key}: {reason}")

    try:
        robot = find_robot(plan.plan.plant)
        database = load_database(robot.contract)
        mapping = load_mapping(robot.name, robot.mapping, robot.contract)
        channels = load_sensor_spec(robot.name, robot.sensors).channels
    except (RobotError, ContractError, MappingError, SensorSpecError) as error:
        fail("plan.plant", str(error))
    try:
        fmu = find_fmu(robot.fmu, plan.plant.fmi)
        variables = read_variables(fmu)
        interface = read_interface(variables, fmu.name)
    except (FileNotFoundError, PlantConfigError, InterfaceError) as error:
        fail("plan.plant", str(error))
    _check_params(plan, variables, fail)
    _check_operator(plan, robot, fail)
    _check_impacts(plan, robot, interface, fail)
    _check_obstacles(plan, robot, interface, fail)
    _check_faults(plan, robot, channels, {m.name for m in database.messages}, fail)
    sources = MetricSources(tuple(detector_ids(robot.contract)), frozenset(m.name for m in database.messages),
                            plan.dut.node != "none", plan.golden is not None,
                            bool(plan.obstacle) or any(not isinstance(i, PulseImpact) for i in plan.impact),
                            bool(mapping.actuators))
    _check_expectations(plan, sources, fail)
    _check_golden(plan, variables, channels, robot, fail)
    _check_dut(plan, fail)
    return robot, interface


def _check_params(plan: Plan, variables: dict, fail) -> None:
    for name in plan.plant.params:
        spec = variables.get(name)
        if spec is None:
            fail(f"plant.params.{name}", "the plant FMU has no such parameter")
        if spec.causality != "parameter":
            fail(f"plant.params.{name}", f"is an {spec.causality}, not a parameter (the rig drives inputs)")


def _check_operator(plan: Plan, robot: Robot, fail) -> None:
    goals = goal_messages(robot.contract)
    operator = plan.operator
    if operator.goal not in goals:
        fail("operator.goal", f"{operator.goal!r} is not a goal of the {robot.name} ({', '.join(goals)})")
    if operator.at >= plan.plan.duration:
        fail("operator.at", f"{operator.at} is not inside the run (duration {plan.plan.duration})")
    goal = goals[operator.goal]
    try:
        if goal.cyclic_ns:
            if operator.parameters:
                fail(f"operator.{next(iter(operator.parameters))}", f"goal {operator.goal!r} is streamed: give "
                                                                    f"its values as setpoints")
            if operator.setpoints is None:
                fail("operator.setpoints", f"goal {operator.goal!r} is streamed and needs setpoints")
            names = list(goal.parameters)
            for row in operator.setpoints:
                goal.data_values(dict(zip(names, _split(row[1:], goal))))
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


def _split(values: list[float], goal) -> list[list[float] | float]:
    """A setpoint row's values, cut into the goal's parameters (a vector parameter takes as many as it has
    signals); a row of the wrong length leaves a parameter short, which data_values reports."""
    out, at = [], 0
    for parameter in goal.parameters.values():
        width = len(parameter.signals)
        part = values[at:at + width]
        out.append(part if width > 1 else (part[0] if part else []))
        at += width
    if at != len(values):
        raise GoalError(f"goal {goal.goal!r}: a setpoint row takes t and {at} value(s), got {len(values)}")
    return out


def _check_impacts(plan: Plan, robot: Robot, interface: PlantInterface, fail) -> None:
    duration = plan.plan.duration
    for i, impact in enumerate(plan.impact):
        if impact.kind == "pulse":
            if impact.where is not None and impact.where not in robot.sites:
                fail(f"impact[{i}].where", f"{impact.where!r} is not a contact site of the {robot.name} "
                                           f"({', '.join(robot.sites)})")
            if pulse_site(impact, robot) > interface.pulses.count:
                fail(f"impact[{i}].where", f"the {robot.name} FMU takes no force pulse at {impact.where!r}")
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
            allowed = SENSOR_KINDS[fault.kind].parameters
        else:
            if fault.message is not None and fault.message not in messages:
                fail(f"{key}.message", f"{fault.message!r} is not a message of the {robot.name} bus contract")
            if fault.node is not None and fault.node not in RIG_NODES and fault.kind != "babbling":
                fail(f"{key}.node", f"{fault.node!r} is not a node on the bus ({', '.join(RIG_NODES)})")
            if fault.kind not in BUS_FAULT_KINDS:
                fail(f"{key}.kind", f"{fault.kind!r} is not a bus-fault kind ({', '.join(sorted(BUS_FAULT_KINDS))})")
            allowed = BUS_FAULT_KINDS[fault.kind].parameters
        for parameter in fault.parameters:
            if parameter not in allowed:
                fail(f"{key}.{parameter}", f"unknown parameter for kind {fault.kind!r} "
                                           f"(allowed: {', '.join(sorted(allowed)) or 'none'})")


def _check_expectations(plan: Plan, sources: MetricSources, fail) -> None:
    available = available_metrics(sources)
    for i, expectation in enumerate(plan.expect):
        metric = expectation.metric
        if metric.startswith(TIMING_PREFIX):
            fail(f"expect[{i}].metric", f"{metric!r} is a wall-clock figure: it is reported, never expected (no "
                                        f"timed asserts)")
        if metric.startswith("golden.") and plan.golden is None:
            fail(f"expect[{i}].metric", "golden.max_deviation needs a [golden] section")
        if metric not in available:
            fail(f"expect[{i}].metric", f"no producer computes {metric!r} for this plant, contract and DUT")


def _check_golden(plan: Plan, variables: dict, channels, robot: Robot, fail) -> None:
    if plan.golden is None:
        return
    from harness.traces import trace_columns

    known = trace_columns(variables, channels, robot.contract)
    for signal in plan.golden.signals:
        if signal not in known:
            fail("golden.signals", f"{signal!r} is not a trace column (truth.<output>, measured.<channel>, "
                                   f"diag.<signal>)")
    for signal in plan.golden.tolerance:
        if signal not in plan.golden.signals:
            fail(f"golden.tolerance.{signal}", "not one of golden.signals")


def _check_dut(plan: Plan, fail) -> None:
    """The DUT node must import (the one place the rig imports production code: by the path the plan names)."""
    if plan.dut.node in ("none", "external"):
        return
    from harness.dut_loader import DutLoadError, load_dut_class

    try:
        load_dut_class(plan.dut.node)
    except DutLoadError as error:
        fail("dut.node", str(error).removeprefix("dut.node: "))
