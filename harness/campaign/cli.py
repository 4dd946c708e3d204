"""`harness campaign CAMPAIGN.toml` (run it into its store; runs already stored are skipped) and `harness campaign
schema` (the campaign file's JSON Schema). Every call ends with the report and the JUnit summary in the store's
folder. Exit 0 when every run is stored and every judged measurement met (no run ended in error, the breakpoints
within their [[expect]] limits), 1 when one is unmet, 2 for a bad campaign file, 3 when a signal stopped it (the
finished runs stay stored)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("campaign", metavar="CAMPAIGN", help="the campaign file, or `schema` for its JSON Schema")
    parser.add_argument("--workers", type=int, default=1, metavar="N",
                        help="worker processes of the local Dask cluster (default 1)")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler (tcp://HOST:PORT) "
                                                               "instead of a local cluster")
    parser.add_argument("--store", metavar="DIR", help="the result store's folder (default: the campaign's)")
    parser.add_argument("--outputs", action="store_true",
                        help="keep every run's outputs (CAN log, traces, result.json) under <store>/runs/<key>/")
    parser.add_argument("--retry-errors", action="store_true",
                        help="run again the stored runs that ended in error (a dead worker, a refused point)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    from harness.campaign.schema import json_schema

    if args.campaign == "schema":
        print(json.dumps(json_schema(), indent=2))
        return 0
    from harness.campaign.engine import EngineOptions, SchedulerUnreachable, run_campaign
    from harness.campaign.resolve import CampaignError, load_campaign
    from harness.campaign.store import ResultStore

    if args.workers < 1:
        print("harness campaign: --workers must be at least 1", file=sys.stderr)
        return 2
    try:
        campaign = load_campaign(args.campaign)
        store = ResultStore(Path(args.store) if args.store else campaign.store)
        if campaign.model.sweep is not None:
            from harness.campaign.store import SWEEP_FILE

            ResultStore(store.folder, SWEEP_FILE)      # readable, or one line now rather than a traceback later
    except (CampaignError, ValueError) as error:
        print(str(error), file=sys.stderr)
        return 2
    options = EngineOptions(args.workers, args.scheduler, args.outputs, not args.no_progress, args.retry_errors)
    try:
        outcome = run_campaign(campaign, options, store)
    except SchedulerUnreachable as error:
        print(str(error), file=sys.stderr)
        return 2
    except OSError as error:
        print(f"harness campaign: {store.folder}: cannot write the result store ({error})", file=sys.stderr)
        return 2
    name = campaign.model.campaign.name
    if outcome.breakpoints is not None:
        from harness.campaign.search import format_table

        print(format_table(outcome.breakpoints))
    print(f"campaign {name}: {outcome.total} runs, {outcome.stored_before} stored before, {outcome.ran} ran now "
          f"({outcome.errors} ended in error); store {store.path}")
    if outcome.interrupted:
        print(f"harness campaign: interrupted; {outcome.total - outcome.stored_before - outcome.ran} runs left: run "
              "it again to finish", file=sys.stderr)
        return 3
    return _judged(campaign, store, outcome)


def _judged(campaign, store, outcome) -> int:
    """The report and the JUnit summary from the store; exit 1 when a judged measurement is unmet."""
    from harness.campaign.report import write_campaign_outputs

    try:
        verdict, measurements = write_campaign_outputs(campaign.model, store, outcome.keys, outcome.breakpoints)
    except OSError as error:
        print(f"harness campaign: {store.folder}: cannot write the report ({error})", file=sys.stderr)
        return 2
    for measurement in measurements:
        if measurement.judged and not measurement.passed:
            print(f"  unmet: {measurement.describe()}")
    print(f"{verdict.upper()}  campaign {campaign.model.campaign.name}: report {store.folder / 'report.html'}, "
          f"JUnit {store.folder / 'junit.xml'}")
    return 0 if verdict == "pass" else 1
