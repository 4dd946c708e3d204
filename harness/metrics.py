"""The metric names a run can report and a plan can expect (DESIGN.md §3, `<thing>.<quantity>`), each with its
unit; per-detector metrics exist for every detector id of the bus contract."""
from __future__ import annotations

import re

DETECTOR_METRICS = {
    "recall": "1", "false_alarms": "1", "false_alarm_rate": "1/s", "latency_median": "s", "latency_p95": "s",
    "force_error": "N", "direction_error": "rad", "detections": "1",
}

RUN_METRICS = {
    "truth.episodes": "1",
    "force.error": "N", "force.direction_error": "rad", "contact.location_error": "m",
    "stiffness.estimate": "N/m", "stiffness.relative_error": "1", "stiffness.class_correct": "1",
    "map.error": "m", "map.entries": "1",
    "admittance.peak_force": "N", "admittance.settling_time": "s",
    "bus.load_max": "1", "bus.load_mean": "1", "bus.frames_lost": "1", "bus.error_frames": "1",
    "bus.rejected_commands": "1",
    "safety.command_timeouts": "1",
    "dut.frames_missing": "1", "dut.frames_frozen": "1", "dut.frames_corrupted": "1", "dut.frames_wrong_length": "1",
    "golden.max_deviation": "1",
}

TIMING_PREFIX = "timing."
DETECTORS = ("lw", "lp", "lvn_raw", "lvn", "dim", "mo", "torque", "torque_rate")
_DETECTOR_METRIC = re.compile(r"^(?P<detector>[a-z_]+)\.(?P<quantity>[a-z_0-9]+)$")


def metric_unit(name: str) -> str | None:
    """The unit of a known metric, or None if the name is not one."""
    if name in RUN_METRICS:
        return RUN_METRICS[name]
    match = _DETECTOR_METRIC.match(name)
    if match and match["detector"] in DETECTORS and match["quantity"] in DETECTOR_METRICS:
        return DETECTOR_METRICS[match["quantity"]]
    return None


def known_metric_names() -> list[str]:
    return sorted(RUN_METRICS) + [f"{d}.{q}" for d in DETECTORS for q in DETECTOR_METRICS]
