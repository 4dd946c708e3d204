"""A campaign file into its runs: the file read and checked (one-line errors naming the file and key, like a
plan's), its base plans found, every point of the design set into every plan by path, and each resolved plan keyed
by a hash of itself and of the code, FMU and DBC it runs on."""
from __future__ import annotations

import copy
import functools
import glob
import hashlib
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from harness.campaign.designs import first_round, points
from harness.campaign.schema import Campaign, split_path
from harness.plan.loader import PlanError, load_plan_data, validation_text

PROJECT_ROOT = Path(__file__).resolve().parents[2]
#: what a run's outcome depends on besides its plan: the rig's, the DUT's and the contract's sources and data
CODE_FOLDERS = ("harness", "contact", "buscontract", "fixtures", "fmus")
CODE_SUFFIXES = (".py", ".c", ".h", ".toml", ".dbc", ".json", ".csv", ".txt", ".parquet")


class CampaignError(ValueError):
    """A campaign the rig cannot run; str() is one line: `file: key: reason`."""


@dataclass(frozen=True)
class RunSpec:
    """One run: the resolved plan's data, where it came from, its axis values and its store key."""

    key: str
    plan_path: str
    source: str
    point: dict[str, Any]
    data: dict[str, Any]


@dataclass(frozen=True)
class PlanResolver:
    """One base plan: a design point into its RunSpec (the point's values set by path, the run's key)."""

    campaign_path: Path
    plan_path: Path
    base: dict[str, Any]
    code: str
    artifacts: str

    def spec(self, point: dict[str, Any], check: bool = False) -> RunSpec:
        """The run of this point; `check` loads the resolved plan now, so that a bad point is a campaign error."""
        data = copy.deepcopy(self.base)
        for axis_path, value in point.items():
            _set(data, axis_path, value, f"{self.campaign_path}: axis {axis_path}: in {self.plan_path}")
        if check:
            _check(data, self.campaign_path, self.plan_path, point)
        # the source is the plan's own path: a relative golden trace is found beside it (the point is the row's)
        artifacts = self.artifacts if "plant" not in str(point) else _artifact_hashes(self.plan_path, data)
        return RunSpec(run_key(data, self.code, artifacts), str(self.plan_path), str(self.plan_path), point, data)


@dataclass(frozen=True)
class ResolvedCampaign:
    path: Path
    model: Campaign
    plans: list[PlanResolver]
    runs: list[RunSpec]             # a static design's runs (a search's first round)
    store: Path


def load_campaign(path: str | Path) -> ResolvedCampaign:
    path = Path(path)
    model = _read(path)
    plan_paths = _plan_paths(path, model)
    design = _points(path, model)
    code = code_hash()
    plans = [PlanResolver(path, plan_path, base, code, _artifact_hashes(plan_path, base))
             for plan_path, base in ((plan_path, _plan_data(plan_path)) for plan_path in plan_paths)]
    # the design's ends are checked now: a path or value the plan cannot take is named before anything runs
    runs = [plan.spec(point, check=index in (0, len(design) - 1)) for plan in plans
            for index, point in enumerate(design)]
    store = Path(model.campaign.store) if model.campaign.store else Path("out") / "campaigns" / model.campaign.name
    return ResolvedCampaign(path, model, plans, runs, store)


def _read(path: Path) -> Campaign:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CampaignError(f"{path}: no such campaign file") from None
    except OSError as error:
        raise CampaignError(f"{path}: cannot read the campaign file ({error.strerror})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise CampaignError(f"{path}: not a TOML file ({str(error).splitlines()[0]})") from None
    try:
        return Campaign.model_validate(data)
    except ValidationError as error:
        raise CampaignError(f"{path}: {validation_text(error)}") from None


def _plan_paths(path: Path, model: Campaign) -> list[Path]:
    found: list[Path] = []
    for pattern in model.campaign.plans:
        full = pattern if Path(pattern).is_absolute() else str(path.parent / pattern)
        matches = sorted(Path(match) for match in glob.glob(full, recursive=True))
        if not matches:
            raise CampaignError(f"{path}: campaign.plans: {pattern!r} names no plan file")
        found.extend(match for match in matches if match not in found)
    return found


def _points(path: Path, model: Campaign) -> list[dict[str, Any]]:
    if model.campaign.design == "search":
        return first_round(model)
    try:
        return points(model.axis, model.campaign)
    except ValueError as error:
        raise CampaignError(f"{path}: campaign.design: {error}") from None


def _plan_data(plan_path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(plan_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise CampaignError(f"{plan_path}: not a readable plan ({str(error).splitlines()[0]})") from None


def _set(data: dict[str, Any], axis_path: str, value: Any, where: str) -> None:
    """Set the value at the path: missing tables on the way are made (plant.params of a plan without one), list
    elements must exist."""
    parts = split_path(axis_path)
    node: Any = data
    for part, following in zip(parts, parts[1:]):
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                raise CampaignError(f"{where}: the plan has no element [{part}] there")
            node = node[part]
            continue
        if not isinstance(node, dict):
            raise CampaignError(f"{where}: {part!r} is not a table in the plan")
        if part not in node:
            if isinstance(following, int):
                raise CampaignError(f"{where}: the plan has no list {part!r}")
            node[part] = {}
        node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise CampaignError(f"{where}: the plan has no element [{last}] there")
    elif not isinstance(node, dict):
        raise CampaignError(f"{where}: the value's parent is not a table in the plan")
    node[last] = value


def _check(data: dict[str, Any], path: Path, plan_path: Path, point: dict[str, Any]) -> None:
    try:
        load_plan_data(data, f"{plan_path}", json.dumps(data, sort_keys=True))
    except PlanError as error:
        raise CampaignError(f"{path}: at {_point_text(point) or 'the plan as it is'}: {error}") from None


def _point_text(point: dict[str, Any]) -> str:
    return " ".join(f"{axis}={value!r}" for axis, value in point.items())


def run_key(data: dict[str, Any], code: str, artifacts: str) -> str:
    plan = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(f"{plan}\n{code}\n{artifacts}".encode()).hexdigest()[:32]


def code_hash() -> str:
    """The sources and data a run depends on, hashed (built FMUs are hashed per plan, by the artifacts)."""
    digest = hashlib.sha256()
    for folder in CODE_FOLDERS:
        for file in sorted((PROJECT_ROOT / folder).rglob("*")):
            if file.suffix in CODE_SUFFIXES and file.is_file() and "__pycache__" not in file.parts:
                digest.update(str(file.relative_to(PROJECT_ROOT)).encode())
                digest.update(file.read_bytes())
    return digest.hexdigest()


def _artifact_hashes(plan_path: Path, data: dict[str, Any]) -> str:
    """The plant FMU's and the contract DBC's hashes for the plan's robot and FMI version (an axis may set either:
    the resolved plan's, once per pair)."""
    try:
        return _artifacts_of(str(data["plan"]["plant"]), int(data.get("plant", {}).get("fmi", 3)))
    except Exception as error:   # noqa: BLE001 (what the plan runs on cannot be found: named here)
        raise CampaignError(f"{plan_path}: cannot find what the plan runs on ({error})") from None


@functools.lru_cache(maxsize=None)
def _artifacts_of(plant: str, fmi: int) -> str:
    from buscontract.contract import dbc_path
    from harness.plant import find_fmu
    from harness.robot import find_robot

    robot = find_robot(plant)
    fmu = hashlib.sha256(find_fmu(robot.fmu, fmi).read_bytes()).hexdigest()
    dbc = hashlib.sha256(dbc_path(robot.contract).read_bytes()).hexdigest()
    return f"{fmu}:{dbc}"
