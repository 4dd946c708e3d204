"""Loading the contract's DBC files (from package data, or any path), the facts the DBC attributes carry (which
diag signal carries each detector's output), and the one contract fact that is not in a DBC: the priority
classes of the id ranges."""

from __future__ import annotations

import functools
import importlib.resources
import re
from pathlib import Path

import cantools
from cantools.database.can import Database, Message, Signal

_ROBOT_NAME = re.compile(r"[a-z][a-z0-9_]*")

#: Priority classes in arbitration order; each owns an id range [low, high] (11-bit ids).
PRIORITY_CLASSES: tuple[tuple[str, int, int], ...] = (
    ("estop_sync", 0x000, 0x0FF),
    ("command", 0x100, 0x1FF),
    ("sensor", 0x200, 0x2FF),
    ("goal", 0x300, 0x3FF),
    ("report", 0x400, 0x4FF),
)


class ContractError(Exception):
    """A DBC of the contract is missing or malformed; the message names the file and the reason."""


def dbc_path(contract: str, diag: bool = False) -> Path:
    """Path of a contract's main-bus (or `diag`) DBC. A contract key is either the name of a contract shipped in
    this package (`buscontract/dbc/<name>.dbc`) or the path of a main-bus DBC file (ending in `.dbc`) anywhere;
    its diagnostics DBC sits beside it as `<stem>_diag.dbc`."""
    if contract.endswith(".dbc"):
        main = Path(contract)
        return main.with_name(f"{main.stem}_diag.dbc") if diag else main
    if not _ROBOT_NAME.fullmatch(contract):
        raise ContractError(f"contract {contract!r}: expected a packaged contract name (lower-case letters, digits "
                            f"and '_') or the path of a .dbc file")
    name = f"{contract}_diag.dbc" if diag else f"{contract}.dbc"
    return Path(str(importlib.resources.files("buscontract") / "dbc" / name))


def load_dbc(path: str | Path) -> Database:
    """Load one DBC file strictly (overlapping signals, bad lengths are errors); signals keep the file's order."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ContractError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ContractError(f"{path}: cannot read: {error}") from None
    try:
        return cantools.database.load_string(text, database_format="dbc", strict=True, sort_signals=None)
    except Exception as error:  # cantools raises ParseError, UnsupportedDatabaseFormatError, ValueError, …
        reason = " ".join(str(error).split()) or type(error).__name__
        raise ContractError(f"{path}: {reason}") from None


@functools.lru_cache(maxsize=None)
def load_database(robot: str, diag: bool = False) -> Database:
    """The robot's main-bus database (`diag=True`: its diagnostics channel), loaded once per process."""
    return load_dbc(dbc_path(robot, diag))


def contract_version(database: Database) -> tuple[int, int]:
    """(major, minor) from the database's ContractVersion attribute, as the Version message reports it."""
    attribute = database.dbc.attributes.get("ContractVersion") if database.dbc else None
    if attribute is None:
        raise ContractError("database has no ContractVersion attribute")
    major, minor = str(attribute.value).split(".")
    return int(major), int(minor)


def priority_class(frame_id: int) -> str:
    """Name of the priority class whose id range holds `frame_id`."""
    for name, low, high in PRIORITY_CLASSES:
        if low <= frame_id <= high:
            return name
    raise ContractError(f"id 0x{frame_id:03X} is outside every priority class")


def dbc_attribute(item: Message | Signal, name: str, default: object = None) -> object:
    """A message's or signal's DBC attribute value (enum attributes as their label), else the definition's default."""
    dbc = item.dbc
    if dbc is None:
        return default
    definition = dbc.attribute_definitions.get(name)
    attribute = dbc.attributes.get(name)
    if attribute is None:
        return definition.default_value if definition is not None else default
    if definition is not None and definition.type_name == "ENUM":
        return definition.choices[int(attribute.value)]
    return attribute.value


def _diag_attribute_table(contract: str, attribute: str) -> dict[str, str]:
    """Attribute value -> signal name over the contract's diag DBC (empty without one), in signal order."""
    try:
        database = load_database(contract, diag=True)
    except ContractError:
        return {}
    return {str(dbc_attribute(s, attribute)): s.name for m in database.messages for s in m.signals
            if dbc_attribute(s, attribute, "")}


@functools.lru_cache(maxsize=None)
def diag_signals(contract: str) -> dict[str, str]:
    """Detector id -> the diag signal carrying its output each sample (DetectorId attributes of the diag DBC)."""
    return _diag_attribute_table(contract, "DetectorId")


@functools.lru_cache(maxsize=None)
def detector_flags(contract: str) -> dict[str, str]:
    """Detector id -> the diag signal flagging its output above threshold (DetectorFlag attributes)."""
    return _diag_attribute_table(contract, "DetectorFlag")
