"""Cost of one 1 ms communication step of each robot's plant FMU (the Tendril, the OctArm, the arm): through harness.plant
(write inputs, doStep, read all outputs), the same three calls as a bare ctypes loop, and the C model alone (one
long doStep, no Python per step). Prints figures and ratios; asserts nothing."""
from __future__ import annotations

import ctypes
import statistics
import time

from harness import fmus
from harness.plant import Plant, find_fmu

STEPS = 20000
REPEATS = 5
H = 1e-3

# Per robot: the inputs written each step (its commands, a pulse, a wall), and a start that moves and touches.
ROBOTS = {
    "Tendril": (["u_cmd_1", "u_cmd_2", "u_cmd_3", "pulse_1_onset", "pulse_1_duration", "pulse_1_peak",
                 "obstacle_1_nx", "obstacle_1_d", "obstacle_1_vx"],
                {"theta_x_start": 0.4}, {"obstacle_1_nx": -1.0, "obstacle_1_d": -0.5}),
    "OctArm": ([f"p_cmd_{i}" for i in range(1, 10)] + ["pulse_3_onset", "pulse_3_duration", "pulse_3_peak",
                                                       "obstacle_1_nx", "obstacle_1_d", "obstacle_1_vx"],
               {"start_in_equilibrium": 0.0, "theta_x_start_3": 0.4},
               {**{f"p_cmd_{i}": 300e3 for i in range(1, 10)}, "obstacle_1_nx": -1.0, "obstacle_1_d": -0.3}),
    # the arm held by gravity-balancing torques against a sphere pressing its forearm: every output read, the 60
    # taxels among them
    "Arm": ([f"tau_m_{i}" for i in range(1, 5)] + ["pulse_2_onset", "pulse_2_duration", "pulse_2_peak",
                                                  "sphere_1_cx", "sphere_1_cy", "sphere_1_vy"],
            {"q_start_1": 0.3, "q_start_4": 0.4},
            {"tau_m_1": 2.0, "tau_m_4": 0.8, "sphere_1_cx": 0.45, "sphere_1_cy": 0.068, "sphere_1_radius": 0.04,
             "sphere_1_stiffness": 8563.0}),
}


def _plant(version: int, model: str = "Tendril") -> Plant:
    _, parameters, inputs = ROBOTS[model]
    plant = Plant(find_fmu(model, version))
    plant.set_parameters(parameters)
    plant.set_inputs(inputs)
    plant.initialize(0.0)
    return plant


def wrapper_us(version: int, model: str = "Tendril", compiled: bool = True) -> float:
    """harness.plant's Binding: its compiled step (one C call), or its ctypes reference_step (three calls)."""
    inputs_written = ROBOTS[model][0]
    with _plant(version, model) as plant:
        binding = plant.bind(inputs_written, plant.names("output"))
        inputs = binding.inputs
        first = inputs[0]
        step = binding.step if compiled else binding.reference_step
        started = time.perf_counter()
        for n in range(STEPS):
            inputs[0] = first
            step(n * H, H)
        return (time.perf_counter() - started) / STEPS * 1e6


def reference_us(version: int, model: str = "Tendril") -> float:
    return wrapper_us(version, model, compiled=False)


def bare_us(version: int, model: str = "Tendril") -> float:
    inputs_written = ROBOTS[model][0]
    with _plant(version, model) as plant:
        dll, instance = plant._fmu.dll, plant._fmu.component
        in_vrs = (ctypes.c_uint32 * len(inputs_written))(*[plant.spec(n).value_reference for n in inputs_written])
        outputs = plant.names("output")
        out_vrs = (ctypes.c_uint32 * len(outputs))(*[plant.spec(n).value_reference for n in outputs])
        values_in = (ctypes.c_double * len(inputs_written))(*[plant.get(n) for n in inputs_written])
        values_out = (ctypes.c_double * len(outputs))()
        n_in, n_out = len(inputs_written), len(outputs)
        first = values_in[0]
        started = time.perf_counter()
        if version == 3:
            set_, step, get = dll.fmi3SetFloat64, dll.fmi3DoStep, dll.fmi3GetFloat64
            flags = [ctypes.c_bool() for _ in range(3)]
            last = ctypes.c_double()
            refs = [ctypes.byref(f) for f in flags] + [ctypes.byref(last)]
            for n in range(STEPS):
                values_in[0] = first
                set_(instance, in_vrs, n_in, values_in, n_in)
                step(instance, n * H, H, True, *refs)
                get(instance, out_vrs, n_out, values_out, n_out)
        else:
            set_, step, get = dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal
            for n in range(STEPS):
                values_in[0] = first
                set_(instance, in_vrs, n_in, values_in)
                step(instance, n * H, H, True)
                get(instance, out_vrs, n_out, values_out)
        return (time.perf_counter() - started) / STEPS * 1e6


def model_us(version: int, model: str = "Tendril") -> float:
    """C model cost per 1 ms of simulated time: doSteps of 5 s each over STEPS ms (the same 10 RK4 substeps per
    ms; the layer allows at most 100 000 substeps in one step)."""
    chunk = 5000                                  # ms per doStep: 50 000 substeps
    with _plant(version, model) as plant:
        started = time.perf_counter()
        for first in range(0, STEPS, chunk):
            plant.do_step(first * H, min(chunk, STEPS - first) * H)
        return (time.perf_counter() - started) / STEPS * 1e6


def best(measure, version: int, model: str = "Tendril") -> float:
    return min(measure(version, model) for _ in range(REPEATS))


def main() -> None:
    fmus.ensure_built()
    for model, (inputs_written, _, _) in ROBOTS.items():
        print(f"{model} FMU, 1 ms communication step, {len(inputs_written)} inputs written, all outputs read; "
              f"best of {REPEATS} x {STEPS} steps")
        print(f"{'FMI':>4} {'harness.plant':>14} {'ctypes ref.':>12} {'bare ctypes':>12} {'C model':>9} "
              f"{'wrapper/bare':>13} {'step/model':>11}")
        for version in (3, 2):
            wrapped, reference = best(wrapper_us, version, model), best(reference_us, version, model)
            bare, alone = best(bare_us, version, model), best(model_us, version, model)
            print(f"{version:>4} {wrapped:>11.2f} us {reference:>9.2f} us {bare:>9.2f} us {alone:>6.2f} us "
                  f"{wrapped / bare:>12.2f}x {wrapped / alone:>10.1f}x")
    print("targets: wrapper <= 1.5x bare; Tendril step <= 10 us; OctArm step <= 100 us (issue 12); "
          "arm step <= 50 us with the 60 taxels read (issue 13)")


if __name__ == "__main__":
    main()
