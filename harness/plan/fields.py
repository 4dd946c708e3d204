"""Building blocks of the plan schema shared by its sections and by the obstacle kinds that own their own schema:
the strict base model (no string or bool read as a number, no NaN or infinity), 3-vectors, the unit-vector and
finiteness checks."""
from __future__ import annotations

import functools
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]


#: Every plan model: strict types (a string or a bool is never read as a number, an int field takes no float) and
#: finite floats only (a value that means "forever" is None or its own key, never inf).
PLAN_MODEL = dict(frozen=True, strict=True, allow_inf_nan=False)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", **PLAN_MODEL)


def key_text(key: object) -> str:
    """A key as a plan shows it: bare if TOML would take it bare, else quoted (a key may hold any character)."""
    text = str(key)
    return text if re.fullmatch(r"[A-Za-z0-9_-]+", text) else json.dumps(text)


def non_finite(value: Any) -> str | None:
    """Where a nested value (tables, arrays) holds a NaN or an infinity ("" for the value itself), else None."""
    stack: list[tuple[str, Any]] = [("", value)]
    while stack:
        where, item = stack.pop()
        if isinstance(item, float) and not math.isfinite(item):
            return where
        if isinstance(item, dict):
            stack.extend((f"{where}.{key_text(key)}" if where else key_text(key), v) for key, v in item.items())
        elif isinstance(item, (list, tuple)):
            stack.extend((f"{where}[{i}]", v) for i, v in enumerate(item))
    return None


def unit_vector(value: list[float], what: str) -> list[float]:
    norm = math.sqrt(sum(c * c for c in value))
    if not norm > 0.0:
        raise ValueError(f"{what} must not be the zero vector")
    if abs(norm - 1.0) > 1e-6:
        raise ValueError(f"{what} must be a unit vector (its norm is {norm:.6g})")
    return value


def path_times(path: list[list[float]]) -> list[list[float]]:
    """A `path` of [[t, value...], ...] rows: its times start at 0 or later and increase."""
    times = [point[0] for point in path]
    if any(b <= a for a, b in zip(times, times[1:])):
        raise ValueError("path times must increase")
    if times[0] < 0:
        raise ValueError("path times must not be negative")
    return path


MATERIALS_FILE = Path(__file__).resolve().parents[2] / "fixtures" / "materials.toml"
DEFAULT_STIFFNESS, DEFAULT_DAMPING = 2000.0, 0.3       # MODELS.md §4a tip contact


@functools.lru_cache(maxsize=1)
def materials() -> dict[str, dict[str, float]]:
    """Object materials by name (fixtures/materials.toml): their Hunt-Crossley stiffness and damping, and a sponge's
    stiffening depth."""
    return tomllib.loads(MATERIALS_FILE.read_text())


class ContactSurface(Strict):
    """What every obstacle's surface has: its Hunt-Crossley constants, given directly or by naming a material."""

    material: str | None = Field(None, description="an object material of fixtures/materials.toml, instead of "
                                                   "stiffness, damping and stiffening")
    stiffness: float = Field(DEFAULT_STIFFNESS, gt=0.0, description="Hunt-Crossley k_c [N/m]")
    damping: float = Field(DEFAULT_DAMPING, ge=0.0, description="Hunt-Crossley alpha_HC [s/m]")
    stiffening: float = Field(0.0, ge=0.0, description="depth [m] at which a sponge's force k_c delta (1 + "
                                                       "(delta/depth)^2) has doubled (MODELS.md §4c); 0 = linear")

    @model_validator(mode="before")
    @classmethod
    def _material(cls, data: Any) -> Any:
        if not isinstance(data, dict) or data.get("material") is None:
            return data
        name = data["material"]
        table = materials()
        if name not in table:
            raise ValueError(f"material {name!r} is not one of {', '.join(table)}")
        given = [key for key in ("stiffness", "damping", "stiffening") if key in data]
        if given:
            raise ValueError(f"give material or {' and '.join(given)}, not both")
        return {**data, **table[name]}
