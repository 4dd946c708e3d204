"""The self-contained HTML report of one run: plots in the style of paper 1 Fig. 3–6 (each detector's output over
time with its threshold, true positives marked, truth contact windows shaded, a no-contact baseline where the plan
ran one), the measurements with limits and margins, bus statistics and the golden-trace comparison. Rebuilt from
result.json and the run's trace file alone (`harness report RESULT`)."""
from __future__ import annotations

import html
import io
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from harness.scoring import CONTACT_FORCE, episodes_from_mask  # noqa: E402
from harness.traces import read_table  # noqa: E402
from harness.truth import largest_site_force  # noqa: E402

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.pass { color: #17703a; font-weight: bold; } .fail { color: #b3261e; font-weight: bold; }
.error { color: #8a4b00; font-weight: bold; } .figure { margin: 0.5em 0; }
"""


def svg_figure(figure) -> str:
    buffer = io.StringIO()
    # no date, and element ids from the content rather than random: the same run gives the same report.html
    with matplotlib.rc_context({"svg.hashsalt": "harness-report"}):
        figure.savefig(buffer, format="svg", bbox_inches="tight", metadata={"Date": None})
    plt.close(figure)
    text = buffer.getvalue()
    return text[text.index("<svg"):]


def _contact_windows(traces: dict[str, np.ndarray], step: float) -> list[tuple[float, float]]:
    time = traces["time"]
    force = largest_site_force(traces)
    return [(time[a], time[b]) for a, b in episodes_from_mask(time, force > CONTACT_FORCE, step)]


def _shade(axis, windows) -> None:
    for start, end in windows:
        axis.axvspan(start, max(end, start + 0.002), color="#f4b400", alpha=0.25, lw=0)


def _force_plot(traces, windows, detections) -> str:
    figure, axis = plt.subplots(figsize=(10, 2.6))
    time = traces["time"]
    axis.plot(time, largest_site_force(traces), color="#333", lw=0.8, label="|F| truth (contact + pulse)")
    _shade(axis, windows)
    for detector, times in detections.items():
        axis.plot(times, [0.0] * len(times), "v", ms=7, label=f"{detector} detections")
    axis.set_xlabel("t [s]")
    axis.set_ylabel("N")
    axis.legend(loc="upper right", fontsize=8)
    axis.set_title("Ground truth: contact force and detections")
    return svg_figure(figure)


def _detector_plot(detector: str, column: str | None, traces, baseline, windows, true_positives,
                   threshold) -> str | None:
    if column is None or column not in traces or np.all(np.isnan(traces[column])):
        return None
    figure, axis = plt.subplots(figsize=(10, 2.6))
    if baseline is not None and column in baseline:
        axis.plot(baseline["time"], baseline[column], color="#9aa0a6", lw=0.7, label="no-contact baseline")
    axis.plot(traces["time"], traces[column], color="#1a73e8", lw=0.8, label=detector)
    _shade(axis, windows)
    if threshold is not None:
        axis.axhline(threshold, color="#b3261e", ls="--", lw=0.9, label=f"threshold {threshold:g}")
    if true_positives:
        values = np.interp(true_positives, traces["time"], np.nan_to_num(traces[column]))
        axis.plot(true_positives, values, "o", color="#17703a", ms=6, mfc="none", label="true positive")
    axis.set_xlabel("t [s]")
    axis.set_title(f"{detector}")
    axis.legend(loc="upper right", fontsize=8)
    return svg_figure(figure)


def _golden_plots(traces, golden_old, golden_spec) -> list[str]:
    plots = []
    if not golden_spec:
        return plots
    decimate = golden_spec.get("decimate", 10)
    for signal in golden_spec.get("signals", []):
        if signal not in traces:
            continue
        figure, axis = plt.subplots(figsize=(10, 2.2))
        axis.plot(traces["time"][::decimate], traces[signal][::decimate], color="#1a73e8", lw=0.9, label="this run")
        if golden_old is not None and signal in golden_old:
            axis.plot(golden_old["time"], golden_old[signal], color="#b3261e", lw=0.9, ls="--", label="golden")
        axis.set_title(signal)
        axis.set_xlabel("t [s]")
        axis.legend(loc="upper right", fontsize=8)
        plots.append(svg_figure(figure))
    return plots


def format_value(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, dict):  # e.g. timing.path: a table inside the cell
        return dict_table(value)
    return html.escape(str(value))


def measurement_table(measurements: list[dict]) -> str:
    rows = ["<tr><th>measurement</th><th>value</th><th>unit</th><th>limit</th><th>margin</th><th>result</th>"
            "<th>requirement</th></tr>"]
    for m in measurements:
        if m["op"] is None:
            continue
        verdict = "pass" if m["passed"] else "fail"
        rows.append(f"<tr><td>{html.escape(m['name'])}</td><td class=num>{format_value(m['value'])}</td>"
                    f"<td>{html.escape(m['unit'])}</td><td>{html.escape(m['op'])} {format_value(m['limit'])}</td>"
                    f"<td class=num>{format_value(m.get('margin'))}</td><td class={verdict}>{verdict}</td>"
                    f"<td>{format_value(m.get('id'))}</td></tr>")
    reported = [m for m in measurements if m["op"] is None]
    table = "<table>" + "".join(rows) + "</table>"
    if reported:
        table += "<h3>Reported (not judged)</h3><table><tr><th>metric</th><th>value</th><th>unit</th></tr>"
        table += "".join(f"<tr><td>{html.escape(m['name'])}</td><td class=num>{format_value(m['value'])}</td>"
                         f"<td>{html.escape(m['unit'])}</td></tr>" for m in reported)
        table += "</table>"
    return table


def dict_table(values: dict[str, Any]) -> str:
    return "<table>" + "".join(f"<tr><th>{html.escape(str(k))}</th><td>{format_value(v)}</td></tr>"
                               for k, v in values.items()) + "</table>"


def render_report(result: dict[str, Any], traces: dict[str, np.ndarray] | None,
                  baseline: dict[str, np.ndarray] | None = None, golden_old: dict[str, np.ndarray] | None = None,
                  golden_spec: dict[str, Any] | None = None, step: float = 0.001) -> str:
    verdict = result["verdict"]
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(result['plan'])}</title>"
             f"<style>{STYLE}</style></head><body>",
             f"<h1>{html.escape(result['plan'])} — <span class={verdict}>{verdict.upper()}</span></h1>"]
    if result.get("reason"):
        parts.append(f"<p>{html.escape(result['reason'])}</p>")
    parts.append(dict_table({"plan file": result.get("plan_path"), "plan sha256": result["plan_sha256"],
                              "seed": result["seed"], "git": result["provenance"].get("git"),
                              "DUT": (result.get("dut") or {}).get("node")}))
    parts.append("<h2>Measurements</h2>" + measurement_table(result["measurements"]))
    events = [e for e in result["events"] if e["t_detected"] is not None]
    detections: dict[str, list[float]] = {}
    for event in events:
        detections.setdefault(event["detector"], []).append(event["t_detected"])
    if traces is not None:
        windows = _contact_windows(traces, step)
        parts.append("<h2>Contact and detections</h2><div class=figure>" +
                     _force_plot(traces, windows, detections) + "</div>")
        thresholds = (result.get("dut") or {}).get("thresholds", {})
        columns = (result.get("dut") or {}).get("diag_columns", {})
        for detector in sorted({e["detector"] for e in result["events"]} | set(thresholds)):
            true_positives = [e["t_detected"] for e in result["events"] if e["detector"] == detector
                              and e["t_true"] is not None and e["t_detected"] is not None]
            plot = _detector_plot(detector, columns.get(detector), traces, baseline, windows, true_positives,
                                  thresholds.get(detector))
            if plot:
                parts.append(f"<h2>Detector {html.escape(detector)}</h2><div class=figure>{plot}</div>")
    bus = {m["name"]: m["value"] for m in result["measurements"] if m["name"].startswith(("bus.", "safety."))}
    if bus:
        parts.append("<h2>Bus</h2>" + dict_table(bus))
    if result.get("golden"):
        parts.append("<h2>Golden trace</h2>" + dict_table(result["golden"]))
        parts.extend(f"<div class=figure>{svg}</div>" for svg in _golden_plots(traces or {}, golden_old, golden_spec))
    parts.append("<h2>Timing (wall clock, reported only)</h2>" + dict_table(result["timing"]))
    parts.append("<h2>Provenance</h2>" + dict_table({k: v for k, v in result["provenance"].items()
                                                     if k != "versions"}))
    parts.append(dict_table(result["provenance"].get("versions", {})))
    parts.append("</body></html>")
    return "\n".join(parts)


def report_from_files(result: dict[str, Any], golden_spec: dict[str, Any] | None = None,
                      golden_old: dict[str, np.ndarray] | None = None, step: float = 0.001) -> str:
    artifacts = result.get("artifacts", {})
    traces = read_table(artifacts["traces"]) if artifacts.get("traces") and Path(artifacts["traces"]).is_file() \
        else None
    baseline_path = artifacts.get("baseline_traces")
    baseline = read_table(baseline_path) if baseline_path and Path(baseline_path).is_file() else None
    if golden_old is None and golden_spec and Path(golden_spec.get("path", "")).is_file():
        golden_old = read_table(golden_spec["path"])
    return render_report(result, traces, baseline, golden_old, golden_spec, step)
