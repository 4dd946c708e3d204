"""Cost of one 1 ms communication step of the Tendril FMU: through harness.plant (write inputs, doStep, read all
outputs), the same three calls as a bare ctypes loop, and the C model alone (one long doStep, no Python per step).
Prints figures and ratios; asserts nothing."""
from __future__ import annotations

import ctypes
import statistics
import time

from harness import fmus
from harness.plant import Plant, find_fmu

STEPS = 20000
REPEATS = 5
H = 1e-3
INPUTS = ["u_cmd_1", "u_cmd_2", "u_cmd_3", "pulse_1_onset", "pulse_1_duration", "pulse_1_peak",
          "obstacle_1_nx", "obstacle_1_d", "obstacle_1_vx"]


def _plant(version: int) -> Plant:
    plant = Plant(find_fmu("Tendril", version))
    plant.set_parameters({"theta_x_start": 0.4})
    plant.set_inputs({"obstacle_1_nx": -1.0, "obstacle_1_d": -0.5})
    plant.initialize(0.0)
    return plant


def wrapper_us(version: int, compiled: bool = True) -> float:
    """harness.plant's Binding: its compiled step (one C call), or its ctypes reference_step (three calls)."""
    with _plant(version) as plant:
        binding = plant.bind(INPUTS, plant.names("output"))
        inputs = binding.inputs
        step = binding.step if compiled else binding.reference_step
        started = time.perf_counter()
        for n in range(STEPS):
            inputs[0] = 1e-4
            step(n * H, H)
        return (time.perf_counter() - started) / STEPS * 1e6


def reference_us(version: int) -> float:
    return wrapper_us(version, compiled=False)


def bare_us(version: int) -> float:
    with _plant(version) as plant:
        dll, instance = plant._fmu.dll, plant._fmu.component
        in_vrs = (ctypes.c_uint32 * len(INPUTS))(*[plant.spec(n).value_reference for n in INPUTS])
        outputs = plant.names("output")
        out_vrs = (ctypes.c_uint32 * len(outputs))(*[plant.spec(n).value_reference for n in outputs])
        values_in = (ctypes.c_double * len(INPUTS))(*[plant.get(n) for n in INPUTS])
        values_out = (ctypes.c_double * len(outputs))()
        n_in, n_out = len(INPUTS), len(outputs)
        started = time.perf_counter()
        if version == 3:
            set_, step, get = dll.fmi3SetFloat64, dll.fmi3DoStep, dll.fmi3GetFloat64
            flags = [ctypes.c_bool() for _ in range(3)]
            last = ctypes.c_double()
            refs = [ctypes.byref(f) for f in flags] + [ctypes.byref(last)]
            for n in range(STEPS):
                values_in[0] = 1e-4
                set_(instance, in_vrs, n_in, values_in, n_in)
                step(instance, n * H, H, True, *refs)
                get(instance, out_vrs, n_out, values_out, n_out)
        else:
            set_, step, get = dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal
            for n in range(STEPS):
                values_in[0] = 1e-4
                set_(instance, in_vrs, n_in, values_in)
                step(instance, n * H, H, True)
                get(instance, out_vrs, n_out, values_out)
        return (time.perf_counter() - started) / STEPS * 1e6


def model_us(version: int) -> float:
    """C model cost per 1 ms of simulated time: doSteps of 5 s each over STEPS ms (the same 10 RK4 substeps per
    ms; the layer allows at most 100 000 substeps in one step)."""
    chunk = 5000                                  # ms per doStep: 50 000 substeps
    with _plant(version) as plant:
        started = time.perf_counter()
        for first in range(0, STEPS, chunk):
            plant.do_step(first * H, min(chunk, STEPS - first) * H)
        return (time.perf_counter() - started) / STEPS * 1e6


def best(measure, version: int) -> float:
    return min(measure(version) for _ in range(REPEATS))


def main() -> None:
    fmus.ensure_built()
    print(f"Tendril FMU, 1 ms communication step, {len(INPUTS)} inputs written, all outputs read; "
          f"best of {REPEATS} x {STEPS} steps")
    print(f"{'FMI':>4} {'harness.plant':>14} {'ctypes ref.':>12} {'bare ctypes':>12} {'C model':>9} "
          f"{'wrapper/bare':>13} {'step/model':>11}")
    for version in (3, 2):
        wrapped, reference = best(wrapper_us, version), best(reference_us, version)
        bare, model = best(bare_us, version), best(model_us, version)
        print(f"{version:>4} {wrapped:>11.2f} us {reference:>9.2f} us {bare:>9.2f} us {model:>6.2f} us "
              f"{wrapped / bare:>12.2f}x {wrapped / model:>10.1f}x")
    print("targets: wrapper <= 1.5x bare; whole step <= 10 us")


if __name__ == "__main__":
    main()
