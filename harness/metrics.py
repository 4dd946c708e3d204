"""The metric names a run can report and a plan can expect (DESIGN.md §3, `<thing>.<quantity>`), each with its
unit, and the producers behind them: a metric exists for a plan only where a producer can compute it for that
plant, contract and DUT, so a plan cannot expect a number no run will ever produce."""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable

from buscontract.contract import diag_signals, load_database
from buscontract.events import (FORCE_REPORT, LOCATION_REPORT, STIFFNESS_REPORT, DetectorTraits, detector_ids,
                                detector_traits)

TIMING_PREFIX = "timing."
TIMING_METRICS = {"timing.lateness_p50": "s", "timing.lateness_p99": "s", "timing.lateness_max": "s",
                  "timing.late_steps": "1", "timing.late_step_fraction": "1",
                  "timing.sync_command_latency_p50": "s", "timing.sync_command_latency_p99": "s"}
ANSWER_METRICS = ("timing.sync_command_latency_p50", "timing.sync_command_latency_p99")   # with a DUT only
DETECTOR_METRICS = {
    "recall": "1", "false_alarms": "1", "false_alarm_rate": "1/s", "latency_median": "s", "latency_p95": "s",
    "detections": "1",
}
SEPARATION_METRICS = {"separation": "1"}                  # for detectors whose output the diag channel carries
FORCE_METRICS = {"force_error": "N"}              # for detectors whose events carry a force estimate
DIRECTION_METRICS = {"direction_error": "rad"}    # for detectors whose events carry a direction
GAUGE_DETECTOR_METRICS = {"gauge_error": "N"}     # force-estimating detectors against the plan's force gauge
GAUGE_METRICS = {"gauge.taps": "1", "gauge.tap_force_mean": "N", "gauge.tap_force_min": "N",
                 "gauge.tap_force_max": "N"}
SURFACE_GOAL = "surface_follow"   # the operator goal whose `force` parameter is a contact-force setpoint [N]
_DETECTOR_METRIC = re.compile(r"^(?P<detector>[a-z_0-9]+)\.(?P<quantity>[a-z_0-9]+)$")


@dataclass(frozen=True)
class MetricSources:
    """What a plan's runs have to compute metrics from."""

    detectors: tuple[str, ...]            # the contract's detector ids (its ContactEventValue value table)
    traits: DetectorTraits                # which of them estimate a force, a direction
    messages: frozenset[str]              # the contract's messages
    has_dut: bool
    has_golden: bool
    has_obstacles: bool
    has_actuators: bool
    diag_detectors: tuple[str, ...] = ()  # detectors whose per-sample output the contract's diag channel carries
    goal: str = ""                        # the operator's goal (the plan's [operator] goal)
    realtime: bool = False                # steps paced by the wall clock (the plan's mode)
    instruments: tuple[str, ...] = ()     # the kinds of the plan's instruments
    watchdog: bool = False                # the robot description has a heartbeat watchdog


Producer = Callable[[MetricSources], dict[str, str]]
PRODUCERS: dict[str, Producer] = {}


def producer(name: str) -> Callable[[Producer], Producer]:
    def add(function: Producer) -> Producer:
        PRODUCERS[name] = function
        return function
    return add


@producer("scoring")
def _scoring(sources: MetricSources) -> dict[str, str]:
    if not sources.has_dut:
        return {}
    out = {f"{d}.{q}": unit for d in sources.detectors for q, unit in DETECTOR_METRICS.items()}
    for detector in sources.detectors:
        if detector in sources.traits.force:
            out.update({f"{detector}.{q}": unit for q, unit in FORCE_METRICS.items()})
        if detector in sources.traits.direction:
            out.update({f"{detector}.{q}": unit for q, unit in DIRECTION_METRICS.items()})
    return out


@producer("separation")
def _separations(sources: MetricSources) -> dict[str, str]:
    return {f"{d}.{q}": unit for d in sources.diag_detectors for q, unit in SEPARATION_METRICS.items()} \
        if sources.has_dut else {}


@producer("truth")
def _truth(sources: MetricSources) -> dict[str, str]:
    return {"truth.episodes": "1"}


@producer("obstacle_map")
def _obstacle_map(sources: MetricSources) -> dict[str, str]:
    if sources.has_dut and sources.has_obstacles and "ObstacleMapEntry" in sources.messages:
        return {"map.error": "m", "map.entries": "1"}
    return {}


@producer("bus")
def _bus(sources: MetricSources) -> dict[str, str]:
    return {"bus.load_max": "1", "bus.load_mean": "1", "bus.frames_lost": "1", "bus.error_frames": "1",
            "bus.frames": "1"}


@producer("safety")
def _safety(sources: MetricSources) -> dict[str, str]:
    """The actuator node's command timeout and the rig's safety functions (harness.safety); the heartbeat watchdog
    only where a DUT takes part."""
    if not sources.has_actuators:
        return {}
    out = {name: "1" for name in ("safety.command_timeouts", "bus.rejected_commands", "safety.limit_violations",
                                  "safety.interlock_trips", "safety.estops", "safety.commands_blocked")}
    out["safety.safe_state_time"] = "s"
    out["safety.silent_after_estop"] = "1"
    if sources.has_dut and sources.watchdog:
        out["safety.watchdog_trips"] = "1"
    return out


@producer("timing")
def _timing(sources: MetricSources) -> dict[str, str]:
    """A real-time run's pacing (harness.realtime) and the DUT's answer time on the wire: wall-clock figures, so
    only a real-time plan may expect them."""
    if not sources.realtime:
        return {}
    return {name: unit for name, unit in TIMING_METRICS.items() if sources.has_dut or name not in ANSWER_METRICS}


@producer("dut_reports")
def _dut_reports(sources: MetricSources) -> dict[str, str]:
    if sources.has_dut and "SensorFrameStatus" in sources.messages:
        return {f"dut.frames_{k}": "1" for k in ("missing", "frozen", "corrupted", "wrong_length")}
    return {}


@producer("force_estimates")
def _force_estimates(sources: MetricSources) -> dict[str, str]:
    """The DUT's force reports against the truth force on the site they name (harness.estimates)."""
    if sources.has_dut and FORCE_REPORT in sources.messages:
        return {"force.error": "N", "force.relative_error": "1", "force.direction_error": "rad",
                "force.reports": "1"}
    return {}


@producer("location_estimates")
def _location_estimates(sources: MetricSources) -> dict[str, str]:
    if sources.has_dut and LOCATION_REPORT in sources.messages:
        return {"contact.location_error": "m", "contact.location_reports": "1"}
    return {}


@producer("stiffness_estimates")
def _stiffness_estimates(sources: MetricSources) -> dict[str, str]:
    """Against the stiffness of the plan's object the robot touches: only with objects."""
    if sources.has_dut and sources.has_obstacles and STIFFNESS_REPORT in sources.messages:
        return {"stiffness.relative_error": "1", "stiffness.class_correct": "1", "stiffness.reports": "1"}
    return {}


@producer("interaction")
def _interaction(sources: MetricSources) -> dict[str, str]:
    """How the DUT's control meets the plan's objects, from the plant's truth (harness.interaction): for a DUT that
    reports forces, i.e. one that acts on contact forces."""
    out: dict[str, str] = {}
    if sources.has_dut and sources.has_obstacles and FORCE_REPORT in sources.messages:
        out.update({"admittance.peak_force": "N", "admittance.force_oscillation": "1", "admittance.penetration": "m"})
    if sources.has_dut and sources.has_obstacles and sources.goal == SURFACE_GOAL:
        out["surface.normal_force_error"] = "1"
    return out


@producer("force_gauge")
def _force_gauge(sources: MetricSources) -> dict[str, str]:
    """The plan's force gauge: its force in each tap, and each force-estimating detector against it (paper 1
    §IV-E's load-cell comparison; harness.instruments.gauge_metrics)."""
    if "force_gauge" not in sources.instruments:
        return {}
    out = dict(GAUGE_METRICS)
    if sources.has_dut:
        out.update({f"{d}.{q}": unit for d in sources.traits.force for q, unit in GAUGE_DETECTOR_METRICS.items()})
    return out


@producer("golden")
def _golden(sources: MetricSources) -> dict[str, str]:
    return {"golden.max_deviation": "1"} if sources.has_golden else {}


def available_metrics(sources: MetricSources) -> dict[str, str]:
    """Every metric some producer computes for these sources, with its unit."""
    out: dict[str, str] = {}
    for produce in PRODUCERS.values():
        out.update(produce(sources))
    return out


def metric_unit(name: str) -> str | None:
    """The unit of a metric name any producer may report (None for an unknown name)."""
    for produce in PRODUCERS.values():
        unit = produce(_EVERYTHING).get(name)
        if unit is not None:
            return unit
    match = _DETECTOR_METRIC.match(name)
    if match:
        return {**DETECTOR_METRICS, **FORCE_METRICS, **DIRECTION_METRICS, **SEPARATION_METRICS,
                **GAUGE_DETECTOR_METRICS}.get(match["quantity"])
    return None


def metric_sources(plan, robot, has_dut: bool, has_actuators: bool) -> MetricSources:
    """What a plan's runs compute metrics from: its robot's contract, its obstacles, golden file and goal, whether
    a DUT takes part and whether the robot has actuators (the loader's and the result's one description)."""
    return MetricSources(tuple(detector_ids(robot.contract)), detector_traits(robot.contract),
                         frozenset(m.name for m in load_database(robot.contract).messages), has_dut,
                         plan.golden is not None, bool(plan.obstacle), has_actuators,
                         tuple(diag_signals(robot.contract)), plan.operator.goal, plan.plan.mode == "realtime",
                         tuple(entry.kind for entry in plan.instrument), robot.safety.watchdog_cycles > 0)


_EVERYTHING = MetricSources((), DetectorTraits(), frozenset({"ObstacleMapEntry", "SensorFrameStatus", FORCE_REPORT,
                                                             LOCATION_REPORT, STIFFNESS_REPORT}), True, True,
                            True, True, goal=SURFACE_GOAL, realtime=True, instruments=("force_gauge",),
                            watchdog=True)
