"""The DUT's own presets, `contact/presets/<robot>.toml`: its nominal model, the shared estimation/detector/event
settings and the named threshold sets. Any unknown preset, key or bad value is a ValueError naming file and key."""
from __future__ import annotations

import math
import tomllib
import typing
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from buscontract.events import detector_ids
from contact.arm_control import ArmControl
from contact.arm_model import ArmModel

PRESET_DIR = Path(__file__).with_name("presets")


@dataclass(frozen=True)
class TendrilModel:
    """The Tendril as the DUT assumes it (MODELS.md §4a): one inextensible section with a tip mass."""

    s: float
    m_tip: float
    R: float
    EI: float
    B: float
    g: tuple[float, float, float]
    T0: float

    @property
    def K_b(self) -> float:
        """Bending stiffness EI/s [N·m/rad]."""
        return self.EI / self.s

    @property
    def sections(self) -> int:
        return 1

    @property
    def dim_mass(self) -> float:
        """The mass the DIM assumes at the tip [kg]."""
        return self.m_tip


@dataclass(frozen=True)
class OctArmModel:
    """The OctArm as the DUT assumes it (MODELS.md §4b): three extensible sections with point masses at their
    tips, three McKibben extensor groups per section (n_par muscles each), base to tip."""

    mass: tuple[float, float, float]
    R: tuple[float, float, float]
    n_par: tuple[float, float, float]
    L0: float
    braid_angle: float
    rest_diameter: float
    k_m: float
    c_m: float
    B_axial: float
    B_bend: float
    p_max: float
    p_nominal: float
    g: tuple[float, float, float]

    @property
    def sections(self) -> int:
        return len(self.mass)

    @property
    def fiber_length(self) -> float:
        """b = L0/cos β0 [m]."""
        return self.L0 / math.cos(self.braid_angle)

    @property
    def area(self) -> float:
        """A0 = π D0²/4 with D0 = rest_diameter/sin β0 [m²]."""
        full = self.rest_diameter / math.sin(self.braid_angle)
        return 0.25 * math.pi * full * full

    @property
    def dim_mass(self) -> float:
        """The DIM's mass: the distal section's tip mass [kg] (MODELS.md §3)."""
        return self.mass[-1]


MODEL_TYPES: dict[str, type] = {"tendril": TendrilModel, "octarm": OctArmModel, "arm": ArmModel}
CONTROL_TYPES: dict[str, type] = {"arm": ArmControl}     # robots whose node's controller reads a [control] table


@dataclass(frozen=True)
class Settings:
    """Estimation, detector and event settings (units in contact/presets/<robot>.toml)."""

    sample_time: float
    filter_corner: float
    filter_stages: int
    warmup: int
    bridge: int
    dim_window: int
    mo_gain: float
    mo_filter_corner: float
    event_release: float
    event_refractory: float
    event_spacing: float

    @property
    def filter_coefficient(self) -> float:
        """a = exp(−2π f_c T_s) of each first-order stage."""
        return math.exp(-2.0 * math.pi * self.filter_corner * self.sample_time)

    @property
    def mo_filter_coefficient(self) -> float | None:
        """a of each of the two stages on the observer's residual; None without that filter."""
        if self.mo_filter_corner == 0.0:
            return None
        return math.exp(-2.0 * math.pi * self.mo_filter_corner * self.sample_time)


@dataclass(frozen=True)
class Preset:
    """One named preset: model, settings and the thresholds of the detectors it runs."""

    robot: str
    name: str
    description: str
    source: Path
    model: TendrilModel | OctArmModel | ArmModel
    settings: Settings
    thresholds: Mapping[str, float]
    control: Any = None                   # the controller's gains ([control]; robots of CONTROL_TYPES)
    offline: str | None = None            # "module:function" replaying a recorded run (the file's `offline`)

    def threshold(self, detector: str) -> float:
        if detector not in self.thresholds:
            raise ValueError(f"{self.source}: presets.{self.name}.thresholds has no {detector!r} "
                             f"(it has {', '.join(self.thresholds) or 'none'})")
        return self.thresholds[detector]

    def with_settings(self, **changes: Any) -> Preset:
        """A copy with some settings replaced (tests, sweeps)."""
        return replace(self, settings=replace(self.settings, **changes))


_SETTING_CHECKS: dict[str, tuple[typing.Callable[[Any], bool], str]] = {
    "sample_time": (lambda v: v > 0.0, "must be > 0"),
    "filter_corner": (lambda v: v > 0.0, "must be > 0"),
    "filter_stages": (lambda v: v >= 0, "must be >= 0"),
    "warmup": (lambda v: v >= 0, "must be >= 0"),
    "bridge": (lambda v: v >= 0, "must be >= 0"),
    "dim_window": (lambda v: v >= 1, "must be >= 1"),
    "mo_gain": (lambda v: v > 0.0, "must be > 0"),
    "mo_filter_corner": (lambda v: v >= 0.0, "must be >= 0 (0: no filter on the residual)"),
    "event_release": (lambda v: 0.0 < v <= 1.0, "must be in (0, 1]"),
    "event_refractory": (lambda v: v >= 0.0, "must be >= 0"),
    "event_spacing": (lambda v: v >= 0.0, "must be >= 0"),
}
_MODEL_CHECKS: dict[str, tuple[typing.Callable[[Any], bool], str]] = {
    "s": (lambda v: v > 0.0, "must be > 0"),
    "m_tip": (lambda v: v > 0.0, "must be > 0"),
    "R": (lambda v: all(x > 0.0 for x in v) if isinstance(v, tuple) else v > 0.0, "must be > 0"),
    "EI": (lambda v: v > 0.0, "must be > 0"),
    "B": (lambda v: v >= 0.0, "must be >= 0"),
    "T0": (lambda v: v >= 0.0, "must be >= 0"),
    "mass": (lambda v: all(x > 0.0 for x in v), "every value must be > 0"),
    "n_par": (lambda v: all(x >= 1.0 and x == int(x) for x in v), "every value must be a whole number >= 1"),
    "L0": (lambda v: v > 0.0, "must be > 0"),
    "braid_angle": (lambda v: 0.0 < v < 0.5 * math.pi, "must lie strictly between 0 and pi/2"),
    "rest_diameter": (lambda v: v > 0.0, "must be > 0"),
    "k_m": (lambda v: v >= 0.0, "must be >= 0"),
    "c_m": (lambda v: v >= 0.0, "must be >= 0"),
    "B_axial": (lambda v: v >= 0.0, "must be >= 0"),
    "B_bend": (lambda v: v >= 0.0, "must be >= 0"),
    "p_max": (lambda v: v > 0.0, "must be > 0"),
    "p_nominal": (lambda v: v > 0.0, "must be > 0"),
    **{name: (lambda v: v > 0.0, "must be > 0") for name in ("m_upper", "com_upper", "upper_length", "m_fore",
                                                                "com_fore", "fore_length", "link_radius", "K_r")},
    "K_J": (lambda v: all(x > 0.0 for x in v), "every value must be > 0"),
    "torque_lsb": (lambda v: all(x > 0.0 for x in v), "every value must be > 0"),
}


_CONTROL_CHECKS: dict[str, tuple[typing.Callable[[Any], bool], str]] = {
    **{name: (lambda v: all(x >= 0.0 for x in v), "every value must be >= 0")
       for name in ("stiffness", "damping", "link_damping")},
    **{name: (lambda v: all(x > 0.0 for x in v), "every value must be > 0")
       for name in ("safe_admittance", "hard_admittance")},
    **{name: (lambda v: v > 0.0, "must be > 0") for name in ("max_speed", "max_acceleration",
                                                              "surface_approach_speed", "surface_force_time",
                                                              "surface_search_distance")},
}


def preset_file(robot: str) -> Path:
    return PRESET_DIR / f"{robot}.toml"


def load_preset(robot: str, name: str, path: Path | str | None = None) -> Preset:
    """The preset `name` of `robot` (from `path`, by default contact/presets/<robot>.toml)."""
    if robot not in MODEL_TYPES:
        raise ValueError(f"unknown robot {robot!r} for presets (known: {', '.join(MODEL_TYPES)})")
    path = Path(path) if path is not None else preset_file(robot)
    data = _read(path)
    _only_keys(path, "", data, {"model", "settings", "presets", "offline"}
               | ({"control"} if robot in CONTROL_TYPES else set()))
    presets = _table(path, "presets", data.get("presets"))
    if name not in presets:
        raise ValueError(f"{path}: unknown preset {name!r} (available: {', '.join(sorted(presets)) or 'none'})")
    where = f"presets.{name}"
    entry = _table(path, where, presets[name])
    setting_names = {f.name for f in fields(Settings)}
    _only_keys(path, where, entry, {"description", "thresholds", "model"} | setting_names
               | ({"control"} if robot in CONTROL_TYPES else set()))
    base = _table(path, "settings", data.get("settings"))
    _build(path, Settings, base, dict.fromkeys(base, "settings"), _SETTING_CHECKS, "settings")   # complete alone
    merged = {**base, **{k: v for k, v in entry.items() if k in setting_names}}
    sources = {k: (where if k in entry else "settings") for k in merged}
    settings = _build(path, Settings, merged, sources, _SETTING_CHECKS, "settings")
    _check_settings(path, settings, sources)
    model_type = MODEL_TYPES[robot]
    model_table = _table(path, "model", data.get("model"))
    _build(path, model_type, model_table, dict.fromkeys(model_table, "model"), _MODEL_CHECKS, "model")  # alone
    overrides = _table(path, f"{where}.model", entry.get("model", {}))
    model_sources = {**dict.fromkeys(model_table, "model"), **dict.fromkeys(overrides, f"{where}.model")}
    model = _build(path, model_type, {**model_table, **overrides}, model_sources, _MODEL_CHECKS, "model")
    description = entry.get("description", "")
    if not isinstance(description, str):
        raise ValueError(f"{path}: {where}.description: must be a string")
    thresholds = _thresholds(path, robot, f"{where}.thresholds", entry.get("thresholds", {}))
    control = _control(path, robot, where, data, entry)
    offline = data.get("offline")
    if offline is not None and (not isinstance(offline, str) or ":" not in offline):
        raise ValueError(f'{path}: offline: must be "module:function", not {offline!r}')
    return Preset(robot, name, description, path, model, settings, thresholds, control, offline)


def _control(path: Path, robot: str, where: str, data: Mapping[str, Any], entry: Mapping[str, Any]) -> Any:
    """The [control] table with the preset's own `control` overrides (None for a robot without one)."""
    if robot not in CONTROL_TYPES:
        return None
    base = _table(path, "control", data.get("control"))
    overrides = _table(path, f"{where}.control", entry.get("control", {}))
    sources = {**dict.fromkeys(base, "control"), **dict.fromkeys(overrides, f"{where}.control")}
    return _build(path, CONTROL_TYPES[robot], {**base, **overrides}, sources, _CONTROL_CHECKS, "control")


def _read(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise ValueError(f"{path}: no preset file") from None
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{path}: not valid TOML ({error})") from None


def _table(path: Path, where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ValueError(f"{path}: {where}: missing or not a table")
    return value


def _only_keys(path: Path, where: str, table: Mapping[str, Any], allowed: set[str]) -> None:
    for key in table:
        if key not in allowed:
            prefix = f"{where}." if where else ""
            raise ValueError(f"{path}: {prefix}{key}: unknown key (allowed: {', '.join(sorted(allowed))})")


def _build(path: Path, cls: type, table: Mapping[str, Any], sources: Mapping[str, str],
           checks: Mapping[str, tuple[typing.Callable[[Any], bool], str]], section: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in fields(cls)]
    for key in table:
        if key not in hints:
            raise ValueError(f"{path}: {sources[key]}.{key}: unknown key (allowed: {', '.join(names)})")
    values = {}
    for name in names:
        where = f"{sources.get(name, section)}.{name}"
        if name not in table:
            raise ValueError(f"{path}: {where}: missing")
        values[name] = _coerce(path, where, table[name], hints[name])
        ok, reason = checks.get(name, (lambda v: True, ""))
        if not ok(values[name]):
            raise ValueError(f"{path}: {where} = {table[name]!r}: {reason}")
    return cls(**values)


def _coerce(path: Path, where: str, value: Any, hint: Any) -> Any:
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{path}: {where} = {value!r}: must be an integer")
        return value
    if hint is float:
        return _number(path, where, value)
    if typing.get_origin(hint) is tuple:
        size = len(typing.get_args(hint))
        if not isinstance(value, list) or len(value) != size:
            raise ValueError(f"{path}: {where} = {value!r}: must be a list of {size} numbers")
        return tuple(_number(path, f"{where}[{i}]", v) for i, v in enumerate(value))
    raise TypeError(f"no TOML coercion for {hint!r}")


def _number(path: Path, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{path}: {where} = {value!r}: must be a finite number")
    return float(value)


def _check_settings(path: Path, settings: Settings, sources: Mapping[str, str]) -> None:
    nyquist = 0.5 / settings.sample_time
    if settings.filter_corner >= nyquist:
        raise ValueError(f"{path}: {sources['filter_corner']}.filter_corner = {settings.filter_corner}: "
                         f"must be below the Nyquist frequency {nyquist} Hz")
    if settings.mo_filter_corner >= nyquist:
        raise ValueError(f"{path}: {sources['mo_filter_corner']}.mo_filter_corner = {settings.mo_filter_corner}: "
                         f"must be below the Nyquist frequency {nyquist} Hz")
    if settings.mo_gain * settings.sample_time >= 1.0:
        raise ValueError(f"{path}: {sources['mo_gain']}.mo_gain = {settings.mo_gain}: "
                         f"mo_gain·sample_time must be < 1 for the discrete observer")


def _thresholds(path: Path, robot: str, where: str, table: Any) -> Mapping[str, float]:
    table = _table(path, where, table)
    known = detector_ids(robot)
    out = {}
    for key, value in table.items():
        if key not in known:
            raise ValueError(f"{path}: {where}.{key}: unknown detector id (the contract has {', '.join(known)})")
        out[key] = _number(path, f"{where}.{key}", value)
        if out[key] <= 0.0:
            raise ValueError(f"{path}: {where}.{key} = {value!r}: must be > 0")
    return MappingProxyType(out)
