"""From a run's record to its Result (DESIGN.md §3 result.json): truth episodes, scoring, golden comparison, the
measurements judged against the plan's expectations, the verdict, provenance — and the sinks that write it."""
from __future__ import annotations

import hashlib
import json
import math
import platform
import subprocess
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from buscontract.contract import dbc_path, diag_signals
from buscontract.events import detector_ids, detector_traits
from harness import golden
from harness.environment import assign_slots, obstacle_models
from harness.estimates import SiteTruth, force_errors, location_errors, stiffness_scores
from harness.json_values import json_safe as _finite
from harness.interaction import SETPOINT_PARAMETER, force_oscillation, normal_force_error, peak_force, penetration
from harness.separation import detector_separations
from harness.measurements import Measurement, judge
from harness.metrics import available_metrics, metric_sources, metric_unit
from harness.plan.loaded import LoadedPlan
from harness.plant import PROJECT_ROOT, find_fmu
from harness.scoring import score_all
from harness.traces import diag_message_signals
from harness.truth import truth_episodes

WATCHDOG_TRIPS = "safety.watchdog_trips"    # a plan that judges it expects its run may end at a trip
VERSIONED = ("fmpy", "python-can", "cantools", "numpy", "pydantic", "pyarrow")


@dataclass
class Result:
    plan: str
    plan_path: str
    plan_sha256: str
    verdict: str                      # "pass" | "fail" | "error"
    reason: str
    seed: int
    measurements: list[Measurement]
    events: list[dict]
    timing: dict[str, Any]            # wall-clock figures and `path` (harness.step_path)
    provenance: dict[str, Any]
    artifacts: dict[str, str] = field(default_factory=dict)
    tags: list[str] = field(default_factory=list)
    golden: dict[str, Any] | None = None
    dut: dict[str, Any] = field(default_factory=dict)
    step: float = 0.001

    @property
    def failed_measurements(self) -> list[Measurement]:
        return [m for m in self.measurements if m.judged and not m.passed]

    def measurement(self, name: str) -> Measurement | None:
        return next((m for m in self.measurements if m.name == name), None)

    def as_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["measurements"] = [m.as_dict() for m in self.measurements]
        return _finite(out)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=PROJECT_ROOT, capture_output=True, text=True,
                             timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=PROJECT_ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return out.stdout.strip() + ("-dirty" if dirty else "") if out.returncode == 0 else "unknown"
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"


def provenance(loaded: LoadedPlan, dut: dict[str, Any]) -> dict[str, Any]:
    robot = loaded.robot
    versions = {"python": platform.python_version()}
    for package in VERSIONED:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return {"git": _git_commit(),
            "fmu_sha256": _sha256(find_fmu(robot.fmu, loaded.plan.plant.fmi)),
            "dbc_sha256": _sha256(dbc_path(robot.contract)), "versions": versions,
            "dut_version": dut.get("version") or None}


def _scored_detectors(loaded: LoadedPlan, record) -> list[str]:
    """Every detector a plan judges, the DUT says it runs (its thresholds), or that reported: a detector that
    runs and never fires scores recall 0, it does not vanish from the record."""
    expected = {e.metric.split(".")[0] for e in loaded.plan.expect}
    declared = set((getattr(record, "dut_info", None) or {}).get("thresholds", {}))
    detected = {d.detector for d in record.detections}
    return [d for d in detector_ids(loaded.robot.contract) if d in expected | declared | detected]


def compute_metrics(loaded: LoadedPlan, record) -> tuple[dict[str, float], list[dict]]:
    plan = loaded.plan
    episodes = truth_episodes(record.traces, plan.plan.step, loaded.interface) if record.traces else []
    metrics, events = score_all(_scored_detectors(loaded, record), episodes, record.detections,
                                record.step_count * plan.plan.step, plan.plan.window,
                                detector_traits(loaded.robot.contract))
    metrics["truth.episodes"] = float(len(episodes))
    if record.traces and loaded.plan.dut.node != "none":
        metrics.update(detector_separations(record.traces, episodes, plan.plan.window, diag_signals(loaded.robot.contract)))
    metrics.update(record.bus)
    metrics.update(record.safety)
    metrics.update(getattr(record, "timing_metrics", {}))
    map_error = _map_error(plan, record.map_entries)
    if map_error is not None:
        metrics["map.error"] = map_error
        metrics["map.entries"] = float(len(record.map_entries))
    if record.traces:
        metrics.update(_estimate_metrics(loaded, record, episodes))
        metrics.update(_gauge_metrics(loaded, record, episodes, events))
    return metrics, events


def _gauge_metrics(loaded: LoadedPlan, record, episodes, events) -> dict[str, float]:
    """The plan's force gauge against the taps and the DUT's force estimates (harness.instruments.gauge_metrics)."""
    gauge = next((entry for entry in loaded.plan.instrument if entry.kind == "force_gauge"), None)
    if gauge is None or f"instrument.{gauge.name}" not in record.traces:
        return {}
    from harness.instruments.gauge_metrics import gauge_metrics

    detectors = [d for d in _scored_detectors(loaded, record) if d in detector_traits(loaded.robot.contract).force]
    return gauge_metrics(record.traces, gauge.name, gauge.rate, episodes, events, loaded.plan.plan.window,
                         detectors)


def _estimate_metrics(loaded: LoadedPlan, record, episodes) -> dict[str, float]:
    """The DUT's force, location and stiffness estimates against the truth, and the interaction figures: every one
    a producer offers for this run (its DUT, contract, objects and goal), null where the run gave nothing to score."""
    plan, robot = loaded.plan, loaded.robot
    offered = available_metrics(metric_sources(plan, robot, record.dut_info.get("node", plan.dut.node) != "none",
                                               bool(record.safety)))
    step, traces, out = plan.plan.step, record.traces, {}
    if "force.error" in offered or "contact.location_error" in offered:
        sites = SiteTruth(traces, robot.sites)
        if "force.error" in offered:
            out.update(force_errors(record.forces, sites, episodes, step))
        if "contact.location_error" in offered:
            out.update(location_errors(record.locations, sites, episodes, step))
    if "stiffness.class_correct" in offered:
        half_spaces, spheres = assign_slots(obstacle_models(plan))
        out.update(stiffness_scores(record.stiffnesses, traces, step, half_spaces, spheres))
    if "admittance.peak_force" in offered:
        out["admittance.peak_force"] = peak_force(traces)
        out["admittance.force_oscillation"] = force_oscillation(traces, episodes)
        out["admittance.penetration"] = penetration(traces, plan, robot, loaded.interface)
    if "surface.normal_force_error" in offered:
        setpoint = plan.operator.parameters.get(SETPOINT_PARAMETER)
        out["surface.normal_force_error"] = normal_force_error(
            traces, episodes, float(setpoint) if isinstance(setpoint, (int, float)) else math.nan)
    return {name: value for name, value in out.items() if name in offered}


def _map_error(plan, entries: dict) -> float | None:
    """Largest distance of an obstacle-map entry to the nearest surface of an obstacle the plan placed."""
    if not entries or not plan.obstacle:
        return None
    models = [m for m in obstacle_models(plan) if m.kind != "plate"]
    return max(min(model.surface_distance(entry.position) for model in models) for entry in entries.values())


def build_result(loaded: LoadedPlan, options, record, baseline=None) -> Result:
    plan = loaded.plan
    metrics, events = compute_metrics(loaded, record) if record.verdict_error is None or record.traces else ({}, [])
    comparison = None
    if plan.golden is not None and record.traces and record.verdict_error is None:
        comparison = golden.compare(record.traces, plan.golden, loaded.path)
        metrics["golden.max_deviation"] = comparison.normalized
    measurements = _measurements(loaded, metrics, comparison)
    verdict, reason = _verdict(record, measurements, comparison)
    result = Result(plan.plan.name, loaded.path, loaded.sha256, verdict, reason,
                    plan.plan.seed if options.seed is None else options.seed, measurements, events, record.timing,
                    provenance(loaded, record.dut_info), dict(record.artifacts), list(plan.plan.tags),
                    _golden_summary(loaded, comparison), _dut_summary(loaded, record), plan.plan.step)
    if baseline is not None:
        result.artifacts["baseline_traces"] = baseline.artifacts.get("traces", "")
    return result


def _dut_summary(loaded: LoadedPlan, record) -> dict[str, Any]:
    """What the record says of the DUT, and which trace column holds each detector's output (the report's)."""
    recorded = set(diag_message_signals(loaded.robot.contract))       # the trace holds the diag message's signals
    columns = {d: f"diag.{signal}" for d, signal in diag_signals(loaded.robot.contract).items() if signal in recorded}
    return {**record.dut_info, "diag_columns": columns} if columns else dict(record.dut_info)


def _golden_summary(loaded: LoadedPlan, comparison) -> dict[str, Any] | None:
    if comparison is None:
        return None
    spec = loaded.plan.golden
    return {**asdict(comparison), "trace": spec.trace, "path": str(golden.golden_path(spec, loaded.path)),
            "signals": list(spec.signals), "decimate": spec.decimate}


def _measurements(loaded: LoadedPlan, metrics: dict[str, float], comparison) -> list[Measurement]:
    judged: list[Measurement] = []
    for expectation in loaded.plan.expect:
        judged.append(judge(expectation.metric, metrics.get(expectation.metric), metric_unit(expectation.metric)
                            or "1", expectation.op, expectation.value, expectation.id))
    if comparison is not None and not any(m.name == "golden.max_deviation" for m in judged):
        judged.append(judge("golden.max_deviation", comparison.normalized, "1", "<=", 1.0, "golden"))
    names = {m.name for m in judged}
    reported = [Measurement(name, value, metric_unit(name) or "1") for name, value in sorted(metrics.items())
                if name not in names]
    return judged + reported


def _verdict(record, measurements: list[Measurement], comparison) -> tuple[str, str]:
    if record.verdict_error is not None:
        return "error", record.verdict_error
    if comparison is not None and comparison.problem:
        return "error", comparison.describe()
    failed = [m for m in measurements if m.judged and not m.passed]
    ended = [f"ended early: {record.ended}"] if getattr(record, "ended", None) else []
    if ended and not any(m.judged and m.name == WATCHDOG_TRIPS for m in measurements):
        # the plan did not expect the trip: what it judged covers only the steps before it
        return "fail", "; ".join([ended[0] + " (the plan expects no watchdog trip)"] +
                                 [m.describe() for m in failed])
    if not failed:
        return "pass", "; ".join(ended)
    reasons = [comparison.describe() if m.name == "golden.max_deviation" and comparison else m.describe()
               for m in failed]
    return "fail", "; ".join(ended + reasons)


def write_result_json(result: Result, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result.as_json(), indent=2, sort_keys=False) + "\n")


def read_result_json(path: Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text())
