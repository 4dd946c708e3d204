"""A robot as data: its description file names the plant FMU, the bus contract, the signal mapping, the sensor
spec, the contact sites and the default DUT node. The rig reads everything robot-specific from here and from the
FMU's own model description, never from code."""
from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.fixture_files import read_toml
from harness.plant import PROJECT_ROOT
from harness.safety import SafetySpec, parse_safety

ROBOT_DIR = PROJECT_ROOT / "fixtures" / "robots"
_NAME = re.compile(r"[a-z][a-z0-9_]*")
_KEYS = {"name", "fmu", "contract", "mapping", "sensors", "sites", "impact_site", "dut", "dut_config", "bus", "safety"}
_BUS_KEYS = {"bitrate", "data_bitrate"}
PACKAGED = "buscontract:"


class RobotError(ValueError):
    """A robot description that cannot be found or read; one line naming the file, the key and why."""


@dataclass(frozen=True)
class BusSettings:
    """The robot's main bus as its electronics run it (a plan may override the bitrates)."""

    bitrate: int = 1_000_000
    data_bitrate: int | None = None        # CAN FD data phase; None = classic CAN

    @property
    def fd(self) -> bool:
        return self.data_bitrate is not None


@dataclass(frozen=True)
class Robot:
    name: str
    source: Path
    fmu: str                               # the FMU's model identifier (build/fmus/fmi<N>/<fmu>.fmu)
    contract: str                          # buscontract contract key: a packaged name or a main-bus .dbc path
    mapping: Path
    sensors: Path
    sites: tuple[str, ...]                 # contact sites 1..N of the FMU interface, by name
    dut: str | None                        # the robot's production DUT node, "module:Class"
    bus: BusSettings
    impact_site: str = ""                  # where a plan's pulse acts when it names no site ("": the first)
    dut_config: Mapping[str, Any] = field(default_factory=dict)   # the production node's config for this robot
    safety: SafetySpec = SafetySpec()      # the heartbeat watchdog and the command-limit interlocks

    def node_config(self, node: str, config: Mapping[str, Any]) -> dict[str, Any]:
        """The config a plan's DUT node is built with: this robot's `dut_config` under the plan's own keys when the
        node is the robot's production node (or external: the same node in its own process), else the plan's."""
        return {**self.dut_config, **config} if node in (self.dut, "external") else dict(config)

    def site_index(self, name: str) -> int:
        """1-based index of a contact site (docs/fmu-interface.md)."""
        return self.sites.index(name) + 1

    @property
    def default_site(self) -> str:
        """The site a pulse acts on when a plan names none: `impact_site`, else the first."""
        return self.impact_site or self.sites[0]

    def signal_mapping(self):
        """The plant-side nodes' mapping (harness.bus.mapping.SignalMapping), checked against the contract."""
        from harness.bus.mapping import load_mapping

        return load_mapping(self.name, self.mapping, self.contract)

    def sensor_spec(self):
        """The sensor chain's specification (harness.sensors.chain.SensorSpec)."""
        from harness.sensors.chain import load_sensor_spec

        return load_sensor_spec(self.name, self.sensors)


def robot_search_path() -> list[Path]:
    """Folders searched for `<robot>.toml`: HARNESS_ROBOT_PATH (os.pathsep-separated) first, then fixtures/robots."""
    extra = [Path(p) for p in os.environ.get("HARNESS_ROBOT_PATH", "").split(os.pathsep) if p]
    return extra + [ROBOT_DIR]


def known_robots() -> list[str]:
    names = {p.stem for folder in robot_search_path() if folder.is_dir() for p in folder.glob("*.toml")}
    return sorted(names)


def find_robot(name: str) -> Robot:
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise RobotError(f"robot name {name!r}: expected lower-case letters, digits and '_'")
    for folder in robot_search_path():
        path = folder / f"{name}.toml"
        if path.is_file():
            return load_robot(path)
    known = ", ".join(known_robots()) or "none"
    raise RobotError(f"no robot description {name}.toml in {', '.join(map(str, robot_search_path()))} "
                     f"(known robots: {known})")


def load_robot(path: str | Path) -> Robot:
    path = Path(path).resolve()
    data = read_toml(path, RobotError, "robot description")

    def fail(key: str, reason: str) -> None:
        raise RobotError(f"{path}: {key}: {reason}")

    unknown = set(data) - _KEYS
    if unknown:
        fail(sorted(unknown)[0], "unknown key")
    for key in ("name", "fmu", "contract", "mapping", "sensors", "sites"):
        if key not in data:
            fail(key, "required key is missing")
    if data["name"] != path.stem:
        fail("name", f"{data['name']!r} must match the file name {path.stem!r}")
    sites = data["sites"]
    if not isinstance(sites, list) or not sites or not all(isinstance(s, str) and _NAME.fullmatch(s) for s in sites):
        fail("sites", "a non-empty list of site names (lower-case letters, digits and '_')")
    if len(set(sites)) != len(sites):
        fail("sites", "site names must be unique")
    impact_site = data.get("impact_site", "")
    if not isinstance(impact_site, str) or (impact_site and impact_site not in sites):
        fail("impact_site", f"{impact_site!r} is not one of the sites ({', '.join(sites)})")
    dut_config = data.get("dut_config", {})
    if not isinstance(dut_config, dict):
        fail("dut_config", "a table of the production node's config keys")
    return Robot(data["name"], path, str(data["fmu"]), _contract(data["contract"], path, fail),
                 _file(data["mapping"], path, "mapping", fail), _file(data["sensors"], path, "sensors", fail),
                 tuple(sites), data.get("dut"), _bus(data.get("bus", {}), fail), impact_site, dut_config,
                 parse_safety(data.get("safety"), fail))


def _file(value: object, source: Path, key: str, fail) -> Path:
    if not isinstance(value, str) or not value:
        fail(key, "a path (relative to the description's folder)")
    resolved = (source.parent / value).resolve()
    if not resolved.is_file():
        fail(key, f"no such file {resolved}")
    return resolved


def _contract(value: object, source: Path, fail) -> str:
    """`buscontract:<name>` names a contract shipped in the buscontract package; anything else is a DBC path."""
    if isinstance(value, str) and value.startswith(PACKAGED):
        return value.removeprefix(PACKAGED)
    if not isinstance(value, str) or not value.endswith(".dbc"):
        fail("contract", 'expected "buscontract:<name>" or the path of a .dbc file')
    return str(_file(value, source, "contract", fail))


def _bus(value: object, fail) -> BusSettings:
    if not isinstance(value, dict):
        fail("bus", "a table")
    unknown = set(value) - _BUS_KEYS
    if unknown:
        fail(f"bus.{sorted(unknown)[0]}", "unknown key")
    for key in _BUS_KEYS & set(value):
        if isinstance(value[key], bool) or not isinstance(value[key], int) or not value[key] > 0:
            fail(f"bus.{key}", "a positive whole number of bit/s")
    return BusSettings(value.get("bitrate", 1_000_000), value.get("data_bitrate"))
