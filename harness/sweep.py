"""Threshold sweeps without a rerun: a recorded run's CAN log replayed through the DUT's offline path (the
"module:function" its preset names, found through the node class and imported by name as the node is, so the rig
never imports `contact`), and every threshold's events scored against the run's own truth. The points are ROC
curves: recall against false alarms per minute of non-contact time, per detector.

The offline path is `function(log_path, robot, preset, config, phase)` returning an object with `thresholds`
({detector: the run's threshold}) and `onsets(detector, threshold)` (the event onsets the node would have reported
[s]). Open loop: where the DUT reacts to a detection, the log holds its reaction at the run's own thresholds."""
from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol, Sequence

import numpy as np

from harness.dut_loader import DutLoadError, load_dut_class, load_node_class
from harness.plan.loaded import LoadedPlan
from harness.scoring import Detection, score_detector
from harness.traces import read_table
from harness.truth import truth_episodes

#: the default thresholds: factors of the run's own, log-spaced (a spec "x0.1:10:25")
DEFAULT_SPEC = "x0.1:10:25"
PER_MINUTE = 60.0


class SweepError(ValueError):
    """A run folder, detector or threshold spec the sweep cannot use (one line, exit 2)."""


class RecordedOutputs(Protocol):
    thresholds: dict[str, float]

    def onsets(self, detector: str, threshold: float) -> list[float]: ...


@dataclass(frozen=True)
class SweepPoint:
    """One detector at one threshold over one run: its events scored as the run's own were."""

    detector: str
    threshold: float
    operating: bool                 # the run's own threshold
    episodes: int
    true_positives: int
    recall: float
    false_alarms: int
    non_contact_time: float         # s
    false_alarms_per_minute: float
    latency_median: float           # s (NaN without a true positive)


@dataclass(frozen=True)
class RecordedRun:
    folder: Path
    loaded: LoadedPlan
    result: dict[str, Any]
    traces: dict[str, np.ndarray]
    can_log: Path


def load_run(folder: str | Path) -> RecordedRun:
    """A run's folder as `harness run` writes it: result.json, the plan as it ran, traces.parquet and the CAN log."""
    from harness.plan.loader import load_plan_data

    folder = Path(folder)
    result_path = folder / "result.json"
    try:
        result = json.loads(result_path.read_text())
    except (OSError, ValueError) as error:
        raise SweepError(f"{result_path}: cannot read the run's result ({error})") from None
    if not isinstance(result, dict):
        raise SweepError(f"{result_path}: not a run's result (a JSON object)")
    plan_file = next((p for p in (folder / "plan.json", folder / "plan.toml") if p.is_file()), None)
    source = result.get("plan_path") or str(plan_file)
    try:
        text = plan_file.read_text() if plan_file else Path(source).read_text()
        data = json.loads(text) if text.lstrip().startswith("{") else tomllib.loads(text)
        loaded = load_plan_data(data, source, text, golden_must_exist=False)
    except (OSError, ValueError) as error:
        raise SweepError(f"{plan_file or source}: cannot read the plan the run ran ({error})") from None
    logs = sorted(p for p in folder.glob("can.*") if p.is_file())
    traces_path = folder / "traces.parquet"
    if not logs or not traces_path.is_file():
        raise SweepError(f"{folder}: a sweep needs the run's CAN log and traces.parquet (run it with --out)")
    import pyarrow as pa

    try:
        traces = read_table(traces_path)
    except (OSError, pa.ArrowException) as error:
        raise SweepError(f"{traces_path}: cannot read the run's traces ({error})") from None
    if "time" not in traces:
        raise SweepError(f"{traces_path}: not a run's traces (no time column)")
    return RecordedRun(folder, loaded, result, traces, logs[0])


def offline_outputs(run: RecordedRun) -> RecordedOutputs:
    """The DUT's offline path over the run's CAN log."""
    dut = run.loaded.plan.dut
    if dut.node == "none":
        raise SweepError(f"{run.loaded.path}: dut.node: the run had no DUT to sweep")
    try:
        node = load_node_class(dut.node)
    except DutLoadError as error:
        raise SweepError(f"{run.loaded.path}: {error}") from None
    try:
        path = node.offline_path(dut.preset, dict(dut.config)) if hasattr(node, "offline_path") else None
        replay = load_dut_class(path) if path is not None else None
    except Exception as error:   # noqa: BLE001 (the node's or the preset's own failure, named)
        reason = str(error).removeprefix("dut.node: ")
        raise SweepError(f"{run.loaded.path}: dut.preset: the offline path of {dut.node}'s preset: {reason}") from None
    if replay is not None and not callable(replay):
        raise SweepError(f"{run.loaded.path}: dut.preset: the offline path {path} is not a function")
    if replay is None:
        raise SweepError(f"{run.loaded.path}: dut.preset: {dut.node}'s preset {dut.preset!r} names no offline path, "
                         "so its detectors cannot be replayed")
    try:
        return replay(str(run.can_log), run.loaded.plan.plan.plant, dut.preset, dict(dut.config),
                      run.loaded.plan.plan.dut_phase)
    except ValueError as error:      # the replay refused the log, the preset or the config
        raise SweepError(f"{run.can_log}: {str(error).splitlines()[0]}") from None


def thresholds_for(spec: str, operating: float) -> list[float]:
    """A threshold spec: `a,b,c` (values), `LOW:HIGH:COUNT` (log-spaced values) or the same with `x` in front
    (factors of the run's own threshold). The run's own threshold is always among them."""
    relative = spec.startswith("x")
    body = spec[1:] if relative else spec
    try:
        if ":" in body:
            low, high, count = body.split(":")
            low_value, high_value, points = float(low), float(high), int(count)
            if not (0 < low_value < high_value and points >= 2):
                raise ValueError("needs 0 < LOW < HIGH and COUNT >= 2")
            values = list(np.geomspace(low_value, high_value, points))
        else:
            values = [float(v) for v in body.split(",") if v.strip()]
    except ValueError as error:
        raise SweepError(f"--thresholds {spec!r}: not a list a,b,c or a range LOW:HIGH:COUNT ({error})") from None
    if relative:
        values = [v * operating for v in values]
    if not values or any(not (math.isfinite(v) and v > 0) for v in values):
        raise SweepError(f"--thresholds {spec!r}: thresholds must be positive numbers")
    return sorted(set(values) | {operating})


def sweep_run(run: RecordedRun, detectors: Sequence[str] | None = None, spec: str = DEFAULT_SPEC,
              outputs: RecordedOutputs | None = None) -> list[SweepPoint]:
    """Every detector (or `detectors`) at every threshold of `spec`, scored against the run's truth."""
    outputs = outputs if outputs is not None else offline_outputs(run)
    wanted = list(detectors) if detectors else list(outputs.thresholds)
    unknown = [d for d in wanted if d not in outputs.thresholds]
    if unknown:
        raise SweepError(f"--detector {', '.join(unknown)}: the run's DUT runs {', '.join(outputs.thresholds)}")
    if len(wanted) > 1 and not spec.startswith("x"):
        raise SweepError(f"--thresholds {spec!r}: values in one unit for several detectors; name one --detector "
                         "or give factors (x0.1:10:25)")
    plan = run.loaded.plan.plan
    episodes = truth_episodes(run.traces, plan.step, run.loaded.interface)
    duration = float(run.result.get("timing", {}).get("simulated_time") or plan.duration)
    points = []
    for detector in wanted:
        operating = outputs.thresholds[detector]
        for threshold in thresholds_for(spec, operating):
            detections = [Detection(t, detector) for t in outputs.onsets(detector, threshold)]
            score, _ = score_detector(detector, episodes, detections, duration, plan.window)
            metrics = score.metrics()
            minutes = score.non_contact_time / PER_MINUTE
            points.append(SweepPoint(detector, float(threshold), threshold == operating, score.episodes,
                                     score.true_positives, metrics[f"{detector}.recall"], score.false_alarms,
                                     score.non_contact_time,
                                     score.false_alarms / minutes if minutes > 0 else math.nan,
                                     metrics[f"{detector}.latency_median"]))
    return points


def point_rows(points: Sequence[SweepPoint], **extra: Any) -> list[dict[str, Any]]:
    return [{**extra, **asdict(point)} for point in points]


def write_points(points: Sequence[SweepPoint], path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(point_rows(points)), str(path))


def format_points(points: Sequence[SweepPoint]) -> str:
    lines = [f"{'detector':<9} {'threshold':>11} {'recall':>7} {'false alarms':>12} {'per min':>8} "
             f"{'latency':>8}"]
    for p in points:
        latency = "-" if math.isnan(p.latency_median) else f"{p.latency_median * 1e3:.0f} ms"
        recall = "-" if math.isnan(p.recall) else f"{p.recall:.2f}"
        lines.append(f"{p.detector:<9} {p.threshold:>11.4g} {recall:>7} {p.false_alarms:>12d} "
                     f"{p.false_alarms_per_minute:>8.2f} {latency:>8}{'  <- the run' if p.operating else ''}")
    return "\n".join(lines)


def add_arguments(parser) -> None:
    parser.add_argument("run", metavar="RUN_DIR", help="a run's folder (harness run --out DIR writes DIR/<plan>/)")
    parser.add_argument("--detector", action="append", metavar="ID",
                        help="a detector to sweep (repeat for more; default: every one the run's DUT runs)")
    parser.add_argument("--thresholds", default=DEFAULT_SPEC, metavar="SPEC",
                        help="a,b,c or LOW:HIGH:COUNT (log-spaced); xLOW:HIGH:COUNT or xa,b for factors of the "
                             f"run's own threshold (default {DEFAULT_SPEC})")
    parser.add_argument("--out", metavar="FILE", help="the points as parquet (default RUN_DIR/sweep.parquet)")


def main(args) -> int:
    import sys

    try:
        run = load_run(args.run)
        points = sweep_run(run, args.detector, args.thresholds)
    except SweepError as error:
        print(str(error), file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else run.folder / "sweep.parquet"
    try:
        write_points(points, out)
    except OSError as error:
        print(f"harness sweep: {out}: cannot write ({error})", file=sys.stderr)
        return 2
    print(format_points(points))
    print(f"{len(points)} points over {points[0].episodes if points else 0} contact episodes; written to {out}")
    return 0
