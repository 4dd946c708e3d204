"""The rig's pytest plugin (entry point `pytest11`): `pytest test_plans/` collects every plan as an item (its tags
as markers; `slow` plans, and any plan over 30 s simulated, are skipped unless `--run-slow`, real-time plans
unless `--run-realtime`), fails with the unmet
expectations, and reports a run that ended in error as a pytest error. A campaign file there (a [campaign] table)
is an item too: its runs on a local Dask cluster into a store of the test's, failing with its unmet judged
measurements. Fixtures `plant`, `can_bus` and `dut` serve tests written in Python."""
from __future__ import annotations

from pathlib import Path

import pytest

SLOW_AFTER_S = 30.0


def pytest_addoption(parser) -> None:
    group = parser.getgroup("harness", "contact-robot HIL rig")
    group.addoption("--run-slow", action="store_true", default=False, help="also run plans tagged slow")
    group.addoption("--run-realtime", action="store_true", default=False,
                    help="also run real-time plans (plan.mode = realtime: paced by the wall clock, in process)")
    group.addoption("--plan-out", default=None, metavar="DIR",
                    help="write each plan's outputs (result.json, CAN log, report) under DIR")
    group.addoption("--campaign-workers", type=_at_least_one, default=2, metavar="N",
                    help="Dask worker processes for a campaign file's runs (default 2)")


def _at_least_one(text: str) -> int:
    import argparse

    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: a campaign needs at least one worker")
    return int(text)


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "slow: long-running plans and tests, run with --run-slow")
    config.addinivalue_line("markers", "plan: a test plan collected from test_plans/")
    config.addinivalue_line("markers", "campaign: a campaign file collected from test_plans/")


def pytest_collect_file(file_path: Path, parent):
    if file_path.suffix == ".toml" and "test_plans" in file_path.parts:
        if _is_campaign(file_path):
            return CampaignFile.from_parent(parent, path=file_path)
        return PlanFile.from_parent(parent, path=file_path)
    return None


def _is_campaign(path: Path) -> bool:
    import tomllib

    try:
        return "campaign" in tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False          # the plan loader names what is wrong with it


def _mark(item, tags) -> None:
    for tag in tags:
        marker = tag.replace("-", "_")
        if marker not in _registered(item.config):
            item.config.addinivalue_line("markers", f"{marker}: test-plan tag")
        item.add_marker(marker)


class PlanError(Exception):
    """The plan cannot be loaded (reported as a collection error naming file and key)."""


class PlanFile(pytest.File):
    def collect(self):
        from harness.plan.loader import PlanError as LoaderError, load_plan

        try:
            loaded = load_plan(self.path)
        except LoaderError as error:
            raise PlanError(str(error)) from None
        item = PlanItem.from_parent(self, name=loaded.plan.plan.name, loaded=loaded)
        item.add_marker("plan")
        _mark(item, loaded.plan.plan.tags)
        if loaded.plan.plan.duration > SLOW_AFTER_S and "slow" not in loaded.plan.plan.tags:
            item.add_marker("slow")
        yield item


def _registered(config) -> set[str]:
    return {line.split(":")[0].split("(")[0].strip() for line in config.getini("markers")}


class RunEndedInError(Exception):
    """A plan's run ended with verdict "error"; pytest reports it as an error, not a failure."""


class ExpectationsNotMet(AssertionError):
    pass


class PlanItem(pytest.Item):
    def __init__(self, *, loaded, **kwargs):
        super().__init__(**kwargs)
        self.loaded = loaded
        self.result = None

    def setup(self) -> None:
        from harness.outputs.sinks import write_outputs
        from harness.runner import RunOptions, run_plan

        if "slow" in self.keywords and not self.config.getoption("--run-slow"):
            pytest.skip("slow plan: run with --run-slow")
        if self.loaded.plan.plan.mode == "realtime" and not self.config.getoption("--run-realtime"):
            pytest.skip("a real-time plan: it takes its duration in wall time and judges this machine's timing; run "
                        "it with `harness acceptance` or --run-realtime")
        out = self.config.getoption("--plan-out")
        out_dir = Path(out) if out else self.config._tmp_path_factory.mktemp("plans")  # noqa: SLF001
        try:
            self.result = run_plan(self.loaded, RunOptions(out_dir=str(out_dir)))
        except ValueError as error:  # bad input found only when the run is built (e.g. the DUT's config)
            raise RunEndedInError(str(error)) from None
        write_outputs(self.result, out_dir)
        if self.result.verdict == "error":
            raise RunEndedInError(f"{self.loaded.path}: the run ended in error: {self.result.reason}")

    def runtest(self) -> None:
        if self.result.verdict != "pass":
            raise ExpectationsNotMet(self.result.reason)

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, (ExpectationsNotMet, RunEndedInError)):
            report = self.result.artifacts.get("report", "") if self.result else ""
            return f"{self.loaded.path}: {excinfo.value}" + (f"\nreport: {report}" if report else "")
        return super().repr_failure(excinfo, style)

    def reportinfo(self):
        return self.path, None, f"plan {self.name}"


class CampaignFile(pytest.File):
    def collect(self):
        from harness.campaign.resolve import CampaignError, load_campaign

        try:
            campaign = load_campaign(self.path)
        except CampaignError as error:
            raise PlanError(str(error)) from None
        item = CampaignItem.from_parent(self, name=campaign.model.campaign.name, campaign=campaign)
        item.add_marker("campaign")
        _mark(item, campaign.model.campaign.tags)
        yield item


class CampaignItem(pytest.Item):
    def __init__(self, *, campaign, **kwargs):
        super().__init__(**kwargs)
        self.campaign = campaign
        self.outcome = None
        self.judged: list = []

    def setup(self) -> None:
        from harness.campaign.engine import EngineOptions, run_campaign
        from harness.campaign.report import write_campaign_outputs
        from harness.campaign.store import ResultStore

        if "slow" in self.keywords and not self.config.getoption("--run-slow"):
            pytest.skip("slow campaign: run with --run-slow")
        out = self.config.getoption("--plan-out")
        name = self.campaign.model.campaign.name
        folder = Path(out) / "campaigns" / name if out else self.config._tmp_path_factory.mktemp(name)  # noqa: SLF001
        store = ResultStore(folder)
        options = EngineOptions(workers=self.config.getoption("--campaign-workers"), progress=False)
        self.outcome = run_campaign(self.campaign, options, store)
        if self.outcome.interrupted:      # Ctrl-C: the session stops, as it does for a plan
            pytest.exit(f"{self.campaign.path}: the campaign was interrupted (its finished runs are stored)", 2)
        _, self.judged = write_campaign_outputs(self.campaign.model, store, self.outcome.keys,
                                                self.outcome.breakpoints)
        self.report = folder / "report.html"

    def runtest(self) -> None:
        unmet = [m.describe() for m in self.judged if m.judged and not m.passed]
        if unmet:
            raise ExpectationsNotMet("; ".join(unmet))

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, (ExpectationsNotMet, RunEndedInError)):
            return f"{self.campaign.path}: {excinfo.value}\nreport: {getattr(self, 'report', '')}"
        return super().repr_failure(excinfo, style)

    def reportinfo(self):
        return self.path, None, f"campaign {self.name}"


@pytest.fixture
def plant():
    """A factory for plant FMUs by model identifier: `plant("<Model>", fmi_version=3)`, closed after the test."""
    from harness.plant import Plant, find_fmu

    made = []

    def make(model: str, fmi_version: int = 3) -> Plant:
        instance = Plant(find_fmu(model, fmi_version))
        made.append(instance)
        return instance

    yield make
    for instance in made:
        instance.close()


@pytest.fixture
def can_bus():
    """A lockstep CAN bus (harness.bus.network.LockstepNetwork): `can_bus.attach("node")` gives a node's bus."""
    from harness.bus.network import LockstepNetwork

    network = LockstepNetwork()
    yield network
    network.close()


@pytest.fixture
def dut(can_bus):
    """A factory for a DUT node on `can_bus`: `dut("module:Class", preset=None, config={...})`."""
    from harness.dut_loader import load_dut_class

    def make(node: str, preset: str | None = None, config: dict | None = None):
        return load_dut_class(node)(can_bus.attach("dut"), None, preset, config or {})

    return make
