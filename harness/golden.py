"""Golden traces (CI regression on the plant models): a plan names chosen trace signals and per-signal tolerances;
the run is compared sample by sample (decimated) and fails with its largest deviation, the signal and the time.
`harness golden update PLAN` rewrites the file; the report shows the old and the new curves."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.plan.schema import GoldenSection
from harness.plant import PROJECT_ROOT
from harness.traces import read_table, write_table


@dataclass(frozen=True)
class GoldenComparison:
    normalized: float            # max |run − golden| / tolerance over all signals and samples (≤ 1 passes)
    signal: str | None
    time: float | None
    deviation: float | None
    tolerance: float | None
    problem: str | None = None   # a comparison that could not be made (missing file, other samples)

    @property
    def passed(self) -> bool:
        return self.problem is None and self.normalized <= 1.0

    def describe(self) -> str:
        if self.problem:
            return f"golden: {self.problem}"
        return (f"golden: {self.signal} deviates {self.deviation:.3g} from the golden trace at t = {self.time:.4f} s "
                f"(tolerance {self.tolerance:g})")


def golden_path(spec: GoldenSection, plan_path: str | Path | None = None) -> Path:
    """The golden file: a relative `trace` lies beside the plan (against its folder), so a copied plan never
    writes over the project's fixture. Until every caller passes the plan (the loader's existence check does not
    yet), a plan inside the project whose trace is not beside it still finds it against the project root — the
    landed plans' `fixtures/golden/…` paths."""
    path = Path(spec.trace)
    if path.is_absolute():
        return path
    if plan_path is None:
        return PROJECT_ROOT / path
    folder = Path(plan_path).resolve().parent
    beside = folder / path
    if beside.is_file() or not folder.is_relative_to(PROJECT_ROOT):
        return beside
    return PROJECT_ROOT / path


def decimated(traces: dict[str, np.ndarray], spec: GoldenSection) -> dict[str, np.ndarray]:
    return {name: traces[name][::spec.decimate] for name in ["time", *spec.signals]}


def compare(traces: dict[str, np.ndarray], spec: GoldenSection,
            plan_path: str | Path | None = None) -> GoldenComparison:
    path = golden_path(spec, plan_path)
    if not path.is_file():
        return GoldenComparison(math.inf, None, None, None, None,
                                f"no golden file {spec.trace} (write it with `harness golden update PLAN`)")
    golden = read_table(path)
    run = decimated(traces, spec)
    missing = [s for s in spec.signals if s not in golden]
    if missing:
        return GoldenComparison(math.inf, None, None, None, None,
                                f"{spec.trace} lacks {', '.join(missing)} (update it)")
    if len(golden["time"]) != len(run["time"]) or not np.allclose(golden["time"], run["time"], atol=1e-9):
        return GoldenComparison(math.inf, None, None, None, None,
                                f"{spec.trace} has other sample times ({len(golden['time'])} samples, the run "
                                f"{len(run['time'])}): update it")
    worst = GoldenComparison(0.0, None, None, None, None)
    for signal in spec.signals:
        tolerance = spec.tolerance.get(signal, spec.default_tolerance)
        difference = np.abs(run[signal] - golden[signal])
        difference = np.where(np.isnan(run[signal]) & np.isnan(golden[signal]), 0.0, difference)
        difference = np.where(np.isnan(difference), np.inf, difference)
        index = int(np.argmax(difference))
        normalized = difference[index] / tolerance if tolerance > 0 else (0.0 if difference[index] == 0 else math.inf)
        if normalized > worst.normalized or worst.signal is None:
            worst = GoldenComparison(float(normalized), signal, float(run["time"][index]),
                                     float(difference[index]), tolerance)
    return worst


def update(traces: dict[str, np.ndarray], spec: GoldenSection,
           plan_path: str | Path | None = None) -> tuple[Path, dict[str, np.ndarray] | None]:
    """Rewrite the golden file from a run; returns its path and the previous contents (None if there was none)."""
    path = golden_path(spec, plan_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    previous = read_table(path) if path.is_file() else None
    write_table(decimated(traces, spec), path)
    return path, previous
