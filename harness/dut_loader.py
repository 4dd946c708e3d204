"""Where the rig meets production code: the one import of a DUT node, by the dotted path a plan names."""
from __future__ import annotations

import importlib


class DutLoadError(ValueError):
    """The plan's [dut] node cannot be imported or built (bad input: exit 2)."""


def load_dut_class(path: str):
    module_name, _, class_name = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise DutLoadError(f"dut.node: cannot import module {module_name!r}: {error}") from None
    try:
        return getattr(module, class_name)
    except AttributeError:
        raise DutLoadError(f"dut.node: module {module_name!r} has no {class_name!r}") from None
