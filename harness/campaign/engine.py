"""A campaign's runs on Dask distributed: a LocalCluster of worker processes by default, or any running scheduler by
its address. A run is the pure `run_plan` of its resolved plan on a worker, which returns the run's row (and writes
the run's outputs under the store only when asked); the client stores each row as it comes. A run that ends in
error is a row with its reason; a worker that dies under a run is retried once on another, then recorded; a signal
stops the campaign with every finished run stored, and the next call runs the rest."""
from __future__ import annotations

import logging
import math
import sys
import time
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.campaign.resolve import ResolvedCampaign, RunSpec
from harness.campaign.schema import SweepSection
from harness.campaign.store import SWEEP_FILE, ResultStore
from harness.interrupts import INTERRUPTS

SWEEP_SCRATCH = "harness-sweep-"     # a worker's temporary run folder for a sweep whose outputs are not kept
#: seconds the client waits for a finished run before it looks at the signals again
POLL_S = 0.25


class SchedulerUnreachable(RuntimeError):
    """The scheduler named by --scheduler does not answer (one line)."""


@dataclass(frozen=True)
class EngineOptions:
    workers: int = 1
    scheduler: str | None = None          # tcp://HOST:PORT of a running scheduler; None: a LocalCluster
    outputs: bool = False                 # workers also write each run's folder under <store>/runs/<key>/
    progress: bool = True
    retry_errors: bool = False            # run again the stored runs that ended in error


@dataclass
class CampaignOutcome:
    total: int
    stored_before: int
    ran: int
    errors: int
    interrupted: bool
    breakpoints: list[dict[str, Any]] | None = None     # a search's table
    keys: set[str] = field(default_factory=set)         # every run this call asked for (stored or run now)


class CampaignRunner:
    """The cluster (or the scheduler's client) and the store for one campaign: `run(specs)` runs the specs not yet
    stored and returns every spec's row, from the store."""

    def __init__(self, campaign: ResolvedCampaign, options: EngineOptions, store: ResultStore):
        self.campaign, self.options, self.store = campaign, options, store
        self.sweep = campaign.model.sweep
        self.sweeps = ResultStore(store.folder, SWEEP_FILE) if self.sweep is not None else None
        self.outcome = CampaignOutcome(0, 0, 0, 0, False)
        self._client = self._cluster = None

    def __enter__(self) -> "CampaignRunner":
        return self

    def __exit__(self, *exc) -> None:
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def run(self, specs: list[RunSpec]) -> dict[str, dict[str, Any]]:
        retried = {row["key"] for row in self.store.rows if row.get("verdict") == "error"} \
            if self.options.retry_errors else set()
        swept = {row["sweep_key"] for row in self.sweeps.rows} if self.sweeps is not None else set()
        todo = [spec for spec in dict((spec.key, spec) for spec in specs).values()
                if spec.key not in self.store.keys or spec.key in retried
                or (self.sweep is not None and sweep_key(spec, self.sweep) not in swept)]
        self.outcome.keys.update(spec.key for spec in specs)
        self.outcome.total += len({spec.key for spec in specs})
        self.outcome.stored_before += len({spec.key for spec in specs}) - len(todo)
        if todo:
            self._submit_and_collect(todo)
        rows = {row["key"]: row for row in self.store.rows}
        return {spec.key: rows[spec.key] for spec in specs if spec.key in rows}

    def _submit_and_collect(self, todo: list[RunSpec]) -> None:
        from distributed import wait

        client = self._connect()
        out_dir = str(self.store.folder / "runs") if self.options.outputs else None
        name = self.campaign.model.campaign.name
        futures = {client.submit(execute_run, spec, name, out_dir, self.sweep, key=f"run-{spec.key}", pure=False):
                   spec for spec in todo}
        try:
            with client.as_current():
                _collect(futures, (self.store, self.sweeps), self.outcome, self.options, wait, name, self.sweep)
        except KeyboardInterrupt:
            self.outcome.interrupted = True
            client.cancel(list(futures))
            raise

    def _connect(self):
        if self._client is None:
            import dask
            from distributed import Client, LocalCluster

            # a worker dying under a run: the scheduler retries it once elsewhere, then the run's future fails
            # the workers' statistical profiler walks the running thread's stack every 10 ms under the GIL: a
            # run pays for it (bench_campaign.py, one worker: +17-31 % a run with it, +2.5-5.7 % without), and
            # nobody reads the profile here
            dask.config.set({"distributed.scheduler.allowed-failures": 1, "distributed.worker.profile.enabled": False})
            if self.options.scheduler is None:
                # the scheduler's HTTP endpoint moves to a free port when another cluster holds 8787: nothing to say
                warnings.filterwarnings("ignore", message="Port 8787 is already in use", category=UserWarning)
                self._cluster = LocalCluster(n_workers=self.options.workers, threads_per_worker=1, processes=True,
                                             dashboard_address=None, silence_logs=logging.ERROR)
            try:
                self._client = Client(self.options.scheduler or self._cluster, set_as_default=False, timeout="15s")
            except (OSError, TimeoutError) as error:
                raise SchedulerUnreachable(f"harness campaign: no Dask scheduler answers at "
                                           f"{self.options.scheduler}: {error}") from None
        return self._client


def run_campaign(campaign: ResolvedCampaign, options: EngineOptions, store: ResultStore) -> CampaignOutcome:
    """A static design's runs (grid, lhs), or a breakpoint search's rounds (harness.campaign.search)."""
    from harness.campaign.search import run_search

    with CampaignRunner(campaign, options, store) as runner:
        try:
            if campaign.model.campaign.design == "search":
                runner.outcome.breakpoints = run_search(campaign, runner)
            else:
                runner.run(campaign.runs)
        except KeyboardInterrupt:
            runner.outcome.interrupted = True
    return runner.outcome


def _collect(futures: dict, stores: tuple[ResultStore, ResultStore | None], outcome: CampaignOutcome,
             options: EngineOptions, wait, campaign: str, sweep: SweepSection | None) -> None:
    from tqdm import tqdm

    pending = set(futures)
    store, sweeps = stores
    with tqdm(total=len(pending), unit="run", disable=not options.progress, file=sys.stderr) as bar:
        with INTERRUPTS.interruptible():
            while pending:
                try:
                    done, pending = wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
                except TimeoutError:                  # nothing finished yet: look at the signals, wait again
                    continue
                rows = [_row_of(future, futures[future], campaign, sweep) for future in done]
                for row in rows:
                    swept = row.pop("sweep", [])
                    store.add(row, write=False)
                    for point in swept if sweeps is not None else ():
                        sweeps.add(point, write=False)
                if sweeps is not None:                # the sweeps first: a run stored is a run whose sweep is
                    sweeps.write()
                store.write()                         # once per batch: the file grows with the campaign
                outcome.ran += len(rows)
                outcome.errors += sum(row["verdict"] == "error" for row in rows)
                bar.update(len(rows))


def _row_of(future, run: RunSpec, campaign: str, sweep: SweepSection | None) -> dict[str, Any]:
    """The worker's row, or an error row when the run never came back (its worker died twice); with a sweep, its
    error row too, so that the run is not run again on the next call (only --retry-errors does)."""
    try:
        return future.result()
    except Exception as error:   # noqa: BLE001 (KilledWorker and any failure outside run_plan: recorded)
        reason = f"the run did not come back: {type(error).__name__}: {error}"
        row = base_row(run, campaign) | {"verdict": "error", "reason": reason}
        if sweep is not None:
            row["sweep"] = _sweep_error(run, sweep, campaign, f"the run ended in error: {reason}")
        return row


def base_row(run: RunSpec, campaign: str) -> dict[str, Any]:
    row: dict[str, Any] = {"key": run.key, "campaign": campaign, "plan_path": run.plan_path,
                           "plan": run.data.get("plan", {}).get("name", ""),
                           "seed": run.data.get("plan", {}).get("seed", 0)}
    row.update({f"axis.{path}": value for path, value in run.point.items()})
    return row


def execute_run(run: RunSpec, campaign: str, out_dir: str | None, sweep: SweepSection | None = None
                ) -> dict[str, Any]:
    """On a worker: the resolved plan through `run_plan`, as a store row (axis values, verdict, reason, every
    measurement, its limit's pass/fail where judged, and the timing). A plan or run error is a row, not a raise.
    With a sweep, the row's `sweep` holds the sweep's rows (the run's outputs written to a temporary folder when
    they are not kept)."""
    import tempfile

    # a run's warnings (a safe state engaged, a frame refused) are its measurements' business, not the console's
    logging.getLogger("harness").setLevel(logging.ERROR)
    row = base_row(run, campaign)
    if sweep is None or out_dir is not None:
        return _executed(run, row, out_dir, sweep, campaign)
    with tempfile.TemporaryDirectory(prefix=SWEEP_SCRATCH) as folder:
        return _executed(run, row, folder, sweep, campaign, keep=False)


def _executed(run: RunSpec, row: dict[str, Any], out_dir: str | None, sweep: SweepSection | None,
              campaign: str, keep: bool = True) -> dict[str, Any]:
    import json

    from harness.plan.loader import load_plan_data
    from harness.runner import RunOptions, run_plan

    started = time.perf_counter()
    try:
        loaded = load_plan_data(run.data, run.source, json.dumps(run.data, sort_keys=True))
        result = run_plan(loaded, RunOptions(out_dir=None if out_dir is None else str(Path(out_dir) / run.key)))
        if out_dir is not None:
            _write(result, Path(out_dir) / run.key, keep)
    except Exception as error:   # noqa: BLE001 (a bad point or a failed run is a row with its reason)
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        row |= {"verdict": "error", "reason": reason, "wall_time": time.perf_counter() - started,
                "traceback": traceback.format_exc(limit=3)}
        if sweep is not None:
            row["sweep"] = _sweep_error(run, sweep, campaign, f"the run ended in error: {reason}")
        return row
    row.update({"verdict": result.verdict, "reason": result.reason, "wall_time": time.perf_counter() - started,
                "realtime_factor": _finite(result.timing.get("realtime_factor"))})
    for measurement in result.measurements:
        row[f"m.{measurement.name}"] = _finite(measurement.value)
        if measurement.judged:              # several expectations on one metric (a band): all of them must pass
            row[f"pass.{measurement.name}"] = row.get(f"pass.{measurement.name}", True) and bool(measurement.passed)
            margin = _finite(measurement.margin)
            if margin is not None:          # a band's margin is its tighter side's
                row[f"margin.{measurement.name}"] = min(margin, row.get(f"margin.{measurement.name}", math.inf))
    if sweep is not None:
        row["sweep"] = swept_rows(run, Path(out_dir) / run.key / result.plan, sweep, campaign)
    return row


def _write(result, folder: Path, keep: bool) -> None:
    """The run's outputs: every sink when they are kept, only result.json in a sweep's scratch folder."""
    from harness.outputs.sinks import write_outputs
    from harness.result import write_result_json

    if keep:
        write_outputs(result, folder)
    else:
        write_result_json(result, folder / result.plan / "result.json")


def sweep_key(run: RunSpec, sweep: SweepSection) -> str:
    return f"{run.key}-{sweep.digest()}"


def _sweep_base(run: RunSpec, sweep: SweepSection, campaign: str) -> dict[str, Any]:
    base = base_row(run, campaign)
    return {"sweep_key": sweep_key(run, sweep), "run": base.pop("key"), **base}


def _sweep_error(run: RunSpec, sweep: SweepSection, campaign: str, reason: str) -> list[dict[str, Any]]:
    """The one row of a sweep that could not be made: it marks the run's sweep as done, with the reason."""
    return [_sweep_base(run, sweep, campaign) | {"key": f"{sweep_key(run, sweep)}:error", "reason": reason}]


def swept_rows(run: RunSpec, folder: Path, sweep: SweepSection, campaign: str) -> list[dict[str, Any]]:
    """The sweep's rows for one run's folder: one per detector and threshold, or one with the reason it failed."""
    from harness.sweep import SweepError, load_run, point_rows, sweep_run

    try:
        points = sweep_run(load_run(folder), sweep.detectors, sweep.thresholds)
    except SweepError as error:
        return _sweep_error(run, sweep, campaign, str(error))
    except Exception as error:   # noqa: BLE001 (an offline path's own failure: the sweep's row, the run kept)
        return _sweep_error(run, sweep, campaign, f"the offline path failed: {type(error).__name__}: {error}")
    base = _sweep_base(run, sweep, campaign)
    return [base | {"key": f"{base['sweep_key']}:{row['detector']}:{row['threshold']!r}", "reason": ""} | row
            for row in point_rows(points)]


def _finite(value) -> float | None:
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None
