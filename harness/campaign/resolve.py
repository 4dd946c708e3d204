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
from harness.campaign.schema import EVERY, Campaign, Named, split_path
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
    linked: dict[str, list[str]]    # an axis's path -> the paths that take its value too

    def spec(self, point: dict[str, Any], check: bool = False) -> RunSpec:
        """The run of this point; `check` loads the resolved plan now, so that a bad point is a campaign error."""
        data = copy.deepcopy(self.base)
        owners: dict[tuple[int, Any], str] = {}      # each plan value set, and the axis that set it
        for axis_path, value in point.items():
            for path in (axis_path, *self.linked.get(axis_path, ())):
                _set(data, path, value, f"{self.campaign_path}: axis {path}: in {self.plan_path}", owners, axis_path)
        if check:
            _check(data, self.campaign_path, self.plan_path, point)
        # the source is the plan's own path: a relative golden trace is found beside it (the point is the row's)
        paths = [path for axis_path in point for path in (axis_path, *self.linked.get(axis_path, ()))]
        artifacts = self.artifacts if not any("plant" in p for p in paths) else \
            _artifact_hashes(self.plan_path, data)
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
    linked = {axis.path: list(axis.also) for axis in model.axis if axis.also}
    plans = [PlanResolver(path, plan_path, base, code, _artifact_hashes(plan_path, base), linked)
             for plan_path, base in ((plan_path, with_base(_plan_data(plan_path), model.base))
                                     for plan_path in plan_paths)]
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


def _set(data: dict[str, Any], axis_path: str, value: Any, where: str,
         owners: dict[tuple[int, Any], str] | None = None, owner: str = "") -> None:
    """Set the value at the path: missing tables on the way are made (plant.params of a plan without one), list
    elements must exist (by index, or by their `name`); `[*]` is every element of the list that has the rest of
    the path's first key (`fault[*].step`: every fault with a step), at least one. `owners` notes which axis set
    each value: two axes setting one value (`fault[*].step` and `fault[0].step`) is an error."""
    _set_parts(data, split_path(axis_path), value, where, {} if owners is None else owners, owner or axis_path)


def _set_parts(node: Any, parts: list, value: Any, where: str, owners: dict, owner: str) -> None:
    part, rest = parts[0], parts[1:]
    if part == EVERY:
        if not isinstance(node, list):
            raise CampaignError(f"{where}: the plan has no list there for [*]")
        having = [item for item in node if isinstance(item, dict) and rest and rest[0] in item]
        if not having:
            raise CampaignError(f"{where}: no element of the list has {rest[0]!r}" if rest else
                                f"{where}: [*] must be followed by a key")
        for item in having:
            _set_parts(item, rest, value, where, owners, owner)
        return
    if isinstance(part, (int, Named)):
        part = _element(node, part, where)
    elif not isinstance(node, dict):
        raise CampaignError(f"{where}: {part!r} is not a table in the plan" if rest else
                            f"{where}: the value's parent is not a table in the plan")
    if not rest:
        other = owners.setdefault((id(node), part), owner)
        if other != owner:
            raise CampaignError(f"{where}: axis {other} sets this value too")
        node[part] = value
        return
    if isinstance(node, dict) and part not in node:
        if isinstance(rest[0], (int, Named)):
            raise CampaignError(f"{where}: the plan has no list {part!r}")
        node[part] = {}
    _set_parts(node[part], rest, value, where, owners, owner)


def _element(node: Any, selector: int | Named, where: str) -> int:
    """The index of a list's element, by its index or its name."""
    if not isinstance(node, list):
        raise CampaignError(f"{where}: the plan has no list there for [{selector}]")
    if isinstance(selector, Named):
        named = [i for i, item in enumerate(node) if isinstance(item, dict) and item.get("name") == selector]
        if len(named) != 1:
            raise CampaignError(f"{where}: the plan has {len(named) or 'no'} element named {str(selector)!r} there")
        return named[0]
    if selector >= len(node):
        raise CampaignError(f"{where}: the plan has no element [{selector}] there")
    return selector


def with_base(plan: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    """The campaign's [base] added to a plan: lists appended, tables merged key by key, other values set."""
    out = copy.deepcopy(plan)
    for key, value in base.items():
        if isinstance(value, list) and isinstance(out.get(key, []), list):
            out[key] = [*out.get(key, []), *copy.deepcopy(value)]
        elif isinstance(value, dict) and isinstance(out.get(key, {}), dict):
            out[key] = with_base(out.get(key, {}), value)
        else:
            out[key] = copy.deepcopy(value)
    return out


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
