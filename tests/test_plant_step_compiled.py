"""The compiled plant step (harness/kernel/plant_step.c: inputs written, doStep, outputs read through the FMU's
function pointers in one call) against its ctypes reference (`Binding.reference_step`): the same outputs bit for
bit over a run with a pulse and a moving command, the same error naming the same call and time when the set, the
doStep or (for FMI 2.0 and 3.0) the FMU refuses, and the same plant time after."""
from __future__ import annotations

import math

import pytest

from harness.plant import FMUError, Plant, find_fmu

INPUTS = ["u_cmd_1", "T_cmd_2", "pulse_1_onset", "pulse_1_duration", "pulse_1_peak", "obstacle_1_nx", "obstacle_1_d"]
OUTPUTS = ["theta_x", "theta_y", "dtheta_x", "T_1", "site_1_force_x", "site_1_impulse_x", "obstacle_1_force", "time"]


def _run(version: int, compiled: bool, spoil: tuple[str, float] | None) -> list:
    plant = Plant(find_fmu("Tendril", version))
    try:
        plant.set_parameters({"theta_x_start": 0.3})
        plant.initialize(0.0)
        binding = plant.bind(INPUTS, [o for o in OUTPUTS if o != "time"])
        binding.inputs[2:7] = [0.0105, 0.02, 0.5, -1.0, -0.25]
        step = binding.step if compiled else binding.reference_step
        rows = []
        for n in range(150):
            binding.inputs[0] = 2e-5 * n
            step(n * 1e-3, 1e-3)
            rows.append(list(binding.outputs) + [plant.time])
        if spoil is not None:
            name, value = spoil
            binding.inputs[INPUTS.index(name)] = value
            with pytest.raises(FMUError) as raised:
                step(0.15, 1e-3)
            rows.append((str(raised.value), plant.time))
        return rows
    finally:
        plant.close()


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("spoil", [None, ("u_cmd_1", math.nan), ("pulse_1_peak", 1e3)],
                         ids=["clean", "doStep refuses a NaN input", "set refuses a value outside its range"])
def test_the_compiled_step_equals_the_ctypes_reference(version, spoil):
    compiled, reference = _run(version, True, spoil), _run(version, False, spoil)
    assert compiled == reference
    if spoil is not None:
        message = compiled[-1][0]
        call = ("fmi3DoStep" if version == 3 else "fmi2DoStep") if spoil[0] == "u_cmd_1" else \
            ("fmi3SetFloat64" if version == 3 else "fmi2SetReal")
        assert message.startswith(f"Tendril: {call} at t = 0.150000 s returned Error"), message
