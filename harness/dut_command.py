"""The one command line that starts a plan's DUT node in its own process (`python -m <node module> --bus SPEC
--preset NAME --config JSON`), for a run with `--dut external` to print before it waits for the DUT."""
from __future__ import annotations

import json
import os
import shlex
import shutil
import sys

from buscontract.busspec import HUB, HUB_CHANNEL, parse_bus_spec


def dut_module(loaded) -> str | None:
    """The module of the plan's DUT node, or of its robot's production node when the plan says "external"."""
    node = loaded.plan.dut.node
    if node in ("external", "none"):
        node = loaded.robot.dut
    return node.partition(":")[0] if node else None


def dut_bus(spec: str) -> str:
    """The bus spec the DUT joins: a hub spec spelled out with its address (what the rig opened), others as given."""
    parsed = parse_bus_spec(spec)
    if parsed.kind != HUB:
        return spec
    channel = "" if parsed.channel == HUB_CHANNEL else f"/{parsed.channel}"
    query = spec.partition("?")[2]
    return f"hub:{parsed.host}:{parsed.port}{channel}" + (f"?{query}" if query else "")


def _python() -> str:
    """`python` when that is this interpreter on PATH, else the interpreter's full path."""
    found = shutil.which("python")
    if found and os.path.realpath(found) == os.path.realpath(sys.executable):
        return "python"
    return sys.executable


def dut_command(loaded, spec: str, realtime: bool = False) -> str | None:
    """The shell command starting the plan's DUT on `spec` with the plan's preset and config (None if the plan
    and its robot name no DUT node); `--realtime` for a run paced by the wall clock."""
    module = dut_module(loaded)
    if module is None:
        return None
    words = [_python(), "-m", module, "--bus", dut_bus(spec)]
    if loaded.plan.dut.preset:
        words += ["--preset", loaded.plan.dut.preset]
    config = loaded.robot.node_config(loaded.plan.dut.node, loaded.plan.dut.config)
    if config:
        words += ["--config", json.dumps(config, separators=(",", ":"))]
    if realtime:
        words.append("--realtime")
    return shlex.join(words)
