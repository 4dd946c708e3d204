"""The campaign report, one self-contained HTML page rebuilt from the store alone (runs, sweeps, breakpoints): the
judged measurements, the breakpoint table and plot, each metric against each axis per detector with the seeds
(and the other axes) as a band, 2-D margin maps for pairs of axes, ROC curves from the threshold sweeps, and the
runs that ended in error. Plots are inline SVG and the page loads nothing."""
from __future__ import annotations

import html
import math
import os
import re
from collections import defaultdict
from typing import Any, Iterable

from harness.outputs.report import STYLE, dict_table, format_value, measurement_table, svg_figure  # Agg first

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from harness.campaign.judgement import breakpoint_label, verdict  # noqa: E402
from harness.campaign.schema import Axis, Campaign  # noqa: E402
from harness.measurements import Measurement  # noqa: E402

SEED_AXIS = "plan.seed"
DETECTOR_KINDS = (("recall", "recall", "1"), ("false_alarms", "false alarms", "1"),
                  ("latency_median", "median latency", "s"))
MAX_CURVES = 6                   # more values of an axis than this: ROC curves pooled over them
MAX_PLOTTED_METRICS = 8          # judged metrics beyond the detectors' plotted against each axis
_DETECTOR_METRIC = re.compile(r"^m\.([a-z0-9_]+)\.recall$")
COLOURS = plt.rcParams["axes.prop_cycle"].by_key()["color"]
MARGIN_MAP = "RdYlGn"            # red outside the limit, green inside


def render_campaign_report(model: Campaign, runs: list[dict[str, Any]], sweeps: list[dict[str, Any]],
                           breakpoints: list[dict[str, Any]] | None, measurements: list[Measurement]) -> str:
    runs = sorted(runs, key=lambda row: row["key"])             # the store's order is the workers' finishing order
    sweeps = sorted(sweeps, key=lambda row: row["key"])
    name = model.campaign.name
    result = verdict(measurements)
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>campaign {html.escape(name)}</title>"
             f"<style>{STYLE}</style></head><body>",
             f"<h1>campaign {html.escape(name)} — <span class={result}>{result.upper()}</span></h1>"]
    if model.campaign.description:
        parts.append(f"<p>{html.escape(model.campaign.description)}</p>")
    verdicts = {v: sum(row.get("verdict") == v for row in runs) for v in ("pass", "fail", "error")}
    parts.append(dict_table({"design": model.campaign.design, "base plans": ", ".join(sorted(
        {os.path.basename(row.get("plan_path") or "") for row in runs})), "runs": len(runs), **{f"runs {k}": v for k, v in
        verdicts.items()}, "axes": ", ".join(axis.path for axis in model.axis)}))
    parts.append("<h2>Judged</h2>" + measurement_table([m.as_dict() for m in measurements]))
    if breakpoints:
        parts.append("<h2>Breakpoints</h2>" + _breakpoint_table(breakpoints, model) +
                     f"<div class=figure>{_breakpoint_plot(breakpoints, model)}</div>")
    for plan, plan_runs in _by_plan(runs).items():
        ok = [row for row in plan_runs if row.get("verdict") != "error"]
        figures = [svg for axis in _plotted_axes(model, ok) for svg in _metric_plots(ok, axis)]
        figures += _margin_maps(ok, model)
        figures += _roc_plots([row for row in sweeps if row.get("plan_path") == plan and not row.get("reason")],
                              model, model.sweep is not None and model.sweep.relative())
        if figures:
            parts.append(f"<h2>{html.escape(os.path.basename(plan))}</h2>")
            parts.extend(f"<div class=figure>{svg}</div>" for svg in figures)
    parts.append(_reason_table("Sweeps that failed", [row for row in sweeps if row.get("reason") and not str(
        row["reason"]).startswith("the run ended in error")]))       # those runs are listed below
    parts.append(_reason_table("Runs that ended in error", [row for row in runs if row.get("verdict") == "error"]))
    parts.append("</body></html>")
    return "\n".join(parts)


def _reason_table(title: str, rows: list[dict[str, Any]], most: int = 200) -> str:
    """Rows that failed, with their point and reason (the first `most`); nothing when there are none."""
    if not rows:
        return ""
    return (f"<h2>{html.escape(title)}</h2><table><tr><th>plan</th><th>point</th><th>reason</th></tr>" +
            "".join(f"<tr><td>{html.escape(row.get('plan', ''))}</td><td>{html.escape(_point(row))}</td>"
                    f"<td>{html.escape(str(row.get('reason', '')))}</td></tr>" for row in rows[:most]) + "</table>")


def _by_plan(runs: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for row in runs:
        out[row.get("plan_path") or ""].append(row)
    return dict(sorted(out.items()))


def _point(row: dict[str, Any]) -> str:
    return " ".join(f"{k.removeprefix('axis.')}={row[k]}" for k in sorted(row) if k.startswith("axis."))


def _numeric(values: Iterable[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _plotted_axes(model: Campaign, runs: list[dict[str, Any]]) -> list[Axis]:
    """The axes with two or more numeric values among the runs, seeds aside (they are the bands)."""
    axes = []
    for axis in model.axis:
        values = {row.get(f"axis.{axis.path}") for row in runs} - {None}
        if axis.path != SEED_AXIS and len(values) >= 2 and _numeric(values):
            axes.append(axis)
    return axes


def _unit_label(model: Campaign, axis: Axis) -> str:
    searched = model.search is not None and model.search.axis == axis.path
    return f"{axis.path} [{model.campaign.unit}]" if searched and model.campaign.unit else axis.path


def _detectors(runs: list[dict[str, Any]]) -> list[str]:
    return sorted({m[1] for row in runs for key in row if (m := _DETECTOR_METRIC.match(key))})


def _judged_others(runs: list[dict[str, Any]], detectors: list[str]) -> list[str]:
    names = sorted({key.removeprefix("pass.") for row in runs for key in row if key.startswith("pass.")})
    return [n for n in names if n.split(".")[0] not in detectors][:MAX_PLOTTED_METRICS]


def _series(runs: list[dict[str, Any]], axis: Axis, column: str) -> tuple[np.ndarray, ...]:
    """Per axis value: the mean, least and largest of `column` over the runs there (NaN-free values only)."""
    grouped: dict[float, list[float]] = defaultdict(list)
    for row in runs:
        value, x = row.get(column), row.get(f"axis.{axis.path}")
        if isinstance(value, (int, float)) and math.isfinite(value) and x is not None:
            grouped[float(x)].append(float(value))
    xs = np.array(sorted(grouped))
    return (xs, np.array([np.mean(grouped[x]) for x in xs]), np.array([min(grouped[x]) for x in xs]),
            np.array([max(grouped[x]) for x in xs]))


def _metric_plots(runs: list[dict[str, Any]], axis: Axis) -> list[str]:
    detectors = _detectors(runs)
    plots = []
    for kind, label, unit in DETECTOR_KINDS:
        lines = [(d, _series(runs, axis, f"m.{d}.{kind}")) for d in detectors]
        if any(len(series[0]) for _, series in lines):
            plots.append(_band_plot(lines, axis, f"{label} [{unit}] against {axis.path}", label))
    for metric in _judged_others(runs, detectors):
        series = _series(runs, axis, f"m.{metric}")
        if len(series[0]):
            plots.append(_band_plot([(metric, series)], axis, f"{metric} against {axis.path}", metric))
    return plots


def _band_plot(lines, axis: Axis, title: str, ylabel: str) -> str:
    figure, ax = plt.subplots(figsize=(7.5, 3.2))
    for index, (name, (xs, mean, low, high)) in enumerate(lines):
        if not len(xs):
            continue
        colour = COLOURS[index % len(COLOURS)]
        ax.fill_between(xs, low, high, color=colour, alpha=0.18, lw=0)
        ax.plot(xs, mean, marker="o", ms=3, color=colour, label=name)
    if axis.scale == "log":
        ax.set_xscale("log")
    ax.set_title(title + "  (line: mean; band: least to largest over seeds and the other axes)", fontsize=9)
    ax.set_xlabel(axis.path)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    return svg_figure(figure)


def _margin_maps(runs: list[dict[str, Any]], model: Campaign) -> list[str]:
    """For every pair of plotted axes and every judged metric: the mean margin over seeds at each point."""
    axes = _plotted_axes(model, runs)
    margins = sorted({key for row in runs for key in row if key.startswith("margin.")})[:MAX_PLOTTED_METRICS]
    plots = []
    for i, first in enumerate(axes):
        for second in axes[i + 1:]:
            for column in margins:
                plot = _margin_map(runs, first, second, column)
                if plot:
                    plots.append(plot)
    return plots


def _margin_map(runs: list[dict[str, Any]], first: Axis, second: Axis, column: str) -> str | None:
    cells: dict[tuple[float, float], list[float]] = defaultdict(list)
    for row in runs:
        x, y, value = row.get(f"axis.{first.path}"), row.get(f"axis.{second.path}"), row.get(column)
        if x is not None and y is not None and isinstance(value, (int, float)) and math.isfinite(value):
            cells[(float(x), float(y))].append(float(value))
    if len(cells) < 2:
        return None
    points = sorted(cells)
    mean = {point: float(np.mean(cells[point])) for point in points}
    span = max(abs(v) for v in mean.values()) or 1.0
    name = column.removeprefix("margin.")
    if first.values is not None and second.values is not None:   # a grid of given values: one cell each
        figure = _cell_map(mean, span)
    else:                                                          # sampled or searched points: a marker each
        figure, ax = plt.subplots(figsize=(6.0, 4.2))
        scatter = ax.scatter([p[0] for p in points], [p[1] for p in points], c=[mean[p] for p in points],
                             cmap=MARGIN_MAP, vmin=-span, vmax=span, s=120, marker="s", edgecolors="#444",
                             linewidths=0.4)
        for axis, setter in ((first, ax.set_xscale), (second, ax.set_yscale)):
            if axis.scale == "log":
                setter("log")
        figure.colorbar(scatter, ax=ax, label="margin (+ inside the limit)")
    ax = figure.axes[0]
    ax.set_title(f"margin of {name} (mean over seeds)", fontsize=9)
    ax.set_xlabel(first.path)
    ax.set_ylabel(second.path)
    return svg_figure(figure)


def _cell_map(mean: dict[tuple[float, float], float], span: float):
    xs, ys = sorted({p[0] for p in mean}), sorted({p[1] for p in mean})
    grid = np.full((len(ys), len(xs)), np.nan)
    for (x, y), value in mean.items():
        grid[ys.index(y), xs.index(x)] = value
    figure, ax = plt.subplots(figsize=(1.6 + 0.9 * len(xs), 1.4 + 0.55 * len(ys)))
    image = ax.imshow(grid, cmap=MARGIN_MAP, vmin=-span, vmax=span, origin="lower", aspect="auto")
    for (x, y), value in mean.items():
        ax.text(xs.index(x), ys.index(y), f"{value:.2g}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
    ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
    figure.colorbar(image, ax=ax, label="margin (+ inside the limit)")
    return figure


def _roc_plots(sweeps: list[dict[str, Any]], model: Campaign, relative: bool) -> list[str]:
    """One ROC plot per detector: recall against false alarms per minute, the runs pooled per threshold (one curve
    per value of the first axis that has a few, seeds pooled), the runs' own thresholds marked."""
    if not sweeps:
        return []
    grouping = next((axis for axis in model.axis if axis.path != SEED_AXIS and 2 <= len(
        {row.get(f"axis.{axis.path}") for row in sweeps}) <= MAX_CURVES), None)
    plots = []
    for detector in sorted({row["detector"] for row in sweeps}):
        rows = [row for row in sweeps if row["detector"] == detector]
        groups: dict[Any, list[dict[str, Any]]] = defaultdict(list)
        for row in rows:
            groups[row.get(f"axis.{grouping.path}") if grouping else "all runs"].append(row)
        figure, ax = plt.subplots(figsize=(6.0, 4.0))
        for index, (value, members) in enumerate(sorted(groups.items(), key=lambda item: str(item[0]))):
            curve, operating = _pooled(members, relative)
            colour = COLOURS[index % len(COLOURS)]
            label = f"{grouping.path} = {format_value(value)}" if grouping else str(value)
            ax.plot(curve[:, 1], curve[:, 0], marker=".", ms=4, color=colour, label=label)
            if operating is not None:
                ax.plot([operating[1]], [operating[0]], marker="*", ms=11, color=colour, mec="#222", mew=0.6)
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("false alarms per minute of non-contact time")
        ax.set_ylabel("recall")
        ax.set_title(f"ROC of {detector} (★: the runs' own threshold)", fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
        ax.grid(alpha=0.3)
        plots.append(svg_figure(figure))
    return plots


def _pooled(rows: list[dict[str, Any]], relative: bool) -> tuple[np.ndarray, tuple[float, float] | None]:
    """Per threshold (per factor of each run's own threshold for a relative spec: runs whose own thresholds differ
    pool their like points), recall = Σ true positives ÷ Σ episodes and false alarms per minute = Σ false alarms ÷ Σ
    non-contact minutes over the runs; the same for the runs' own thresholds."""
    def pool(members: list[dict[str, Any]]) -> tuple[float, float]:
        episodes = sum(r["episodes"] for r in members)
        minutes = sum(r["non_contact_time"] for r in members) / 60.0
        return (sum(r["true_positives"] for r in members) / episodes if episodes else math.nan,
                sum(r["false_alarms"] for r in members) / minutes if minutes else math.nan)

    own = {(r["run"], r["detector"]): r["threshold"] for r in rows if r["operating"]}
    by_point: dict[float, list[dict[str, Any]]] = defaultdict(list)
    for row in rows:
        value = row["threshold"] / own.get((row["run"], row["detector"]), 1.0) if relative else row["threshold"]
        by_point[float(f"{value:.12g}")].append(row)
    curve = np.array([pool(by_point[t]) for t in sorted(by_point)])
    mine = [row for row in rows if row["operating"]]
    return curve, (pool(mine) if mine else None)


def _breakpoint_table(breakpoints: list[dict[str, Any]], model: Campaign) -> str:
    unit = f" [{model.campaign.unit}]" if model.campaign.unit else ""
    header = ("<tr><th>search</th><th>of</th><th>passes while</th><th>breakpoint" + unit + "</th>"
              "<th>low end (metric)</th><th>high end (metric)</th><th>probes</th><th>outcome</th></tr>")
    rows = [f"<tr><td>{html.escape(row['expect'] or '-')}</td><td>{html.escape(breakpoint_label(row))}</td>"
            f"<td>{html.escape(str(row.get('criterion', '')))}</td>"
            f"<td class=num>{format_value(row['breakpoint'])}</td>"
            f"<td class=num>{format_value(row['low'])} ({format_value(row['low_metric'])})</td>"
            f"<td class=num>{format_value(row['high'])} ({format_value(row['high_metric'])})</td>"
            f"<td class=num>{row['probes']}</td><td>{html.escape(row['outcome'])}</td></tr>"
            for row in sorted(breakpoints, key=lambda r: (r["expect"], breakpoint_label(r)))]
    return "<table>" + header + "".join(rows) + "</table>"


def _breakpoint_plot(breakpoints: list[dict[str, Any]], model: Campaign) -> str:
    """Each metric's breakpoints (one dot per search: seeds, other axes), one row per metric and base plan."""
    axis = model.searched_axis()
    labels = sorted({(os.path.basename(row["plan_path"]), row["expect"]) for row in breakpoints})
    figure, ax = plt.subplots(figsize=(7.5, 0.5 + 0.42 * len(labels)))
    for y, (plan, metric) in enumerate(labels):
        values = [row["breakpoint"] for row in breakpoints if row["expect"] == metric
                  and os.path.basename(row["plan_path"]) == plan and row["breakpoint"] is not None]
        ax.plot(values, [y] * len(values), "o", ms=5, alpha=0.7, color=COLOURS[y % len(COLOURS)])
        if values:
            ax.plot([float(np.median(values))], [y], "|", ms=16, mew=2, color="#222")
    ax.set_yticks(range(len(labels)), [f"{metric} ({plan})" for plan, metric in labels], fontsize=7)
    ax.set_xlim(axis.low, axis.high)
    if axis.scale == "log":
        ax.set_xscale("log")
    ax.set_xlabel(_unit_label(model, axis))
    ax.set_title("breakpoints (dots: one search each; bar: the median)", fontsize=9)
    ax.grid(alpha=0.3)
    return svg_figure(figure)


def write_campaign_outputs(model: Campaign, store, keys: set[str], breakpoints: list[dict[str, Any]] | None,
                           sweeps_store=None) -> tuple[str, list[Measurement]]:
    """report.html and junit.xml in the store's folder, from the rows of this campaign's runs (`keys`) and, with a
    [sweep], of its sweeps (`sweeps_store`, by default the one beside the runs); returns the verdict and the
    measurements."""
    from harness.campaign.judgement import campaign_measurements
    from harness.campaign.store import SWEEP_FILE, ResultStore, write_text_atomically
    from harness.outputs.junit import summary_tree, write_tree

    if model.sweep is not None and sweeps_store is None:
        sweeps_store = ResultStore(store.folder, SWEEP_FILE)

    runs = [row for row in store.rows if row["key"] in keys]
    sweeps = []
    if sweeps_store is not None and model.sweep is not None:      # this [sweep]'s rows, not an earlier one's
        digest = model.sweep.digest()
        sweeps = [row for row in sweeps_store.rows if row["run"] in keys and row["sweep_key"] == f"{row['run']}-{digest}"]
    measurements = campaign_measurements(model, runs, breakpoints, sweeps)
    page = render_campaign_report(model, runs, sweeps, breakpoints, measurements)
    write_text_atomically(page, store.folder / "report.html")
    verdicts = {v: str(sum(row.get("verdict") == v for row in runs)) for v in ("pass", "fail", "error")}
    tree = summary_tree(f"campaign.{model.campaign.name}", measurements,
                        {"runs": str(len(runs)), **{f"runs_{k}": v for k, v in verdicts.items()},
                         "design": model.campaign.design})
    write_tree(tree, store.folder / "junit.xml")
    return verdict(measurements), measurements
