"""Where the rig meets production code: the one import of a DUT node, by the dotted path a plan names, and the
check at load that it is a node (a class with `step`, built as Node(bus, diag, preset, config)) that takes the
plan's preset and config."""
from __future__ import annotations

import importlib
import inspect
from typing import Any


class DutLoadError(ValueError):
    """The plan's [dut] node cannot be imported or built (bad input: exit 2)."""


def load_dut_class(path: str):
    module_name, _, class_name = path.partition(":")
    if not module_name or not class_name:
        raise DutLoadError(f'dut.node: {path!r} is not "module:Class"')
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise DutLoadError(f"dut.node: cannot import module {module_name!r}: {error}") from None
    except Exception as error:  # the module itself fails while it is imported
        raise DutLoadError(f"dut.node: importing {module_name!r} failed: {type(error).__name__}: {error}") from None
    try:
        return getattr(module, class_name)
    except AttributeError:
        raise DutLoadError(f"dut.node: module {module_name!r} has no {class_name!r}") from None


def load_node_class(path: str) -> type:
    """The class `path` names, if it has the node interface: a class with a `step(now_ns)` method, constructible
    as Node(bus, diag, preset, config)."""
    cls = load_dut_class(path)
    if not inspect.isclass(cls):
        raise DutLoadError(f"dut.node: {path} is a {type(cls).__name__}, not a node class")
    if not callable(getattr(cls, "step", None)):
        raise DutLoadError(f"dut.node: {path} has no step(now_ns) method: it is not a DUT node")
    try:
        inspect.signature(cls).bind(None, None, None, {})
    except TypeError as error:
        raise DutLoadError(f"dut.node: {path} cannot be built as Node(bus, diag, preset, config): {error}") from None
    except ValueError:
        pass  # no signature to inspect (a class built in C): building it will tell
    return cls


def check_node(path: str, preset: str | None, config: dict[str, Any]) -> None:
    """Build the node once on a bus of its own (then closed), as a run would: a node that refuses its preset or
    config is bad input, found before the run. DutLoadError names the key (dut.node, dut.preset or dut.config)."""
    from harness.bus.direct import DirectChannel
    from harness.bus.network import LockstepNetwork

    cls = load_node_class(path)
    network, diag = LockstepNetwork(), DirectChannel()
    try:
        cls(network.attach("dut"), diag.attach("dut"), preset, dict(config))
    except Exception as error:  # anything the node raises while it is built: it refused what the plan gave it
        key = "dut.config" if config else "dut.preset" if preset is not None else "dut.node"
        reason = str(error) if isinstance(error, ValueError) else f"{type(error).__name__}: {error}"
        raise DutLoadError(f"{key}: {path} refused it: {reason}") from None
    finally:
        network.close()
        diag.close()
