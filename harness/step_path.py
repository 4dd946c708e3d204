"""Where each part of a rig step ran: compiled (harness._kernel, harness._blf, buscontract._wire) or in Python, and
why, for result.json's `timing.path`. A part that has no compiled form says so with its reason: a run never
switches between the two silently (issue 11)."""
from __future__ import annotations

COMPILED = "compiled"


def step_path(*, lockstep: bool, exact_stuffing: bool, log_format: str | None,
              python_bus_reason: str | None = None, python_plant_side_reason: str | None = None) -> dict[str, str]:
    """The path of every part of a step for a run with this bus (`lockstep` False: an external bus), this stuffing
    mode, this CAN log (None: no log written), for the lockstep bus why it runs in Python (None: compiled), and
    why the plant side (actuator receiver, sensor chain, sensor frames, SYNC, trace row) does (None: compiled)."""
    if log_format is None:
        log = "none: the run writes no CAN log"
    elif log_format == "blf":
        log = COMPILED
    else:
        log = f"python: python-can writes the {log_format} format (only BLF is compiled)"
    frame_lengths = (COMPILED if exact_stuffing else "python: the worst-case formula, cached per length") \
        if lockstep else "none: an external bus has its own timing"
    plant_side = COMPILED if python_plant_side_reason is None else f"python: {python_plant_side_reason}"
    return {
        "plant_step": COMPILED,
        "codec_e2e": COMPILED,
        "frame_lengths": frame_lengths,
        "can_log": log,
        "lockstep_bus": ("none: frames go to an external bus" if not lockstep else
                         COMPILED if python_bus_reason is None else f"python: {python_bus_reason}"),
        "sensor_publisher_sync": plant_side,
        "actuator_receiver": plant_side,
        "sensor_chain": plant_side,
        "traces": plant_side,
        "dut": "python: the DUT is the plan's node (or its own process)",
    }
