"""FMI misuse answers with an error status and a log message, never a crash: raw library calls, no fmpy guards.
The layer refuses what it cannot do: a value outside its declared range (FMI min/max) when it is set; a non-finite
parameter at initialisation; a step needing more than 100 000 substeps, a non-finite input or a pulse shape other
than 0/1 at doStep, changing nothing. Every robot's FMU answers the same (tests/fmu_profiles.py names its own
variables); the tests of one model's physics say so."""
from __future__ import annotations

import ctypes
import math

import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave

from fmu_profiles import PROFILES, ROBOT_MODELS
from harness.plant import find_fmu

OK, ERROR = 0, 3


class RawFmu:
    """An instantiated FMU whose library functions are called directly, statuses returned unchecked."""

    def __init__(self, path, version: int):
        md = read_model_description(str(path))
        self.profile = PROFILES.get(md.modelName)
        cls = FMU3Slave if version == 3 else FMU2Slave
        self.version = version
        self.messages: list[str] = []
        self.fmu = cls(guid=md.guid, unzipDirectory=extract(str(path)),
                       modelIdentifier=md.coSimulation.modelIdentifier, instanceName="misuse")
        if version == 3:
            self.fmu.instantiate(logMessage=lambda env, status, cat, msg: self.messages.append(msg.decode()))
        else:
            self.callbacks = fmi2CallbackFunctions()
            self.callbacks.logger = fmi2CallbackLoggerTYPE(
                lambda env, name, status, cat, msg: self.messages.append(msg.decode()))
            self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self.fmu.instantiate(callbacks=self.callbacks)
        self.dll, self.instance = self.fmu.dll, self.fmu.component
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}

    def set(self, vr: int, value: float) -> int:
        vrs, values = (ctypes.c_uint32 * 1)(vr), (ctypes.c_double * 1)(value)
        if self.version == 3:
            return self.dll.fmi3SetFloat64(self.instance, vrs, 1, values, 1)
        return self.dll.fmi2SetReal(self.instance, vrs, 1, values)

    def get(self, vr: int) -> tuple[int, float]:
        vrs, values = (ctypes.c_uint32 * 1)(vr), (ctypes.c_double * 1)()
        if self.version == 3:
            return self.dll.fmi3GetFloat64(self.instance, vrs, 1, values, 1), values[0]
        return self.dll.fmi2GetReal(self.instance, vrs, 1, values), values[0]

    def do_step(self, t: float, h: float) -> int:
        if self.version == 3:
            flags = [ctypes.c_bool() for _ in range(3)]
            last = ctypes.c_double()
            return self.dll.fmi3DoStep(self.instance, t, h, True, *map(ctypes.byref, flags), ctypes.byref(last))
        return self.dll.fmi2DoStep(self.instance, t, h, True)

    def enter_and_exit_initialization(self) -> int:
        """Enter initialisation mode (asserted OK); the status of leaving it."""
        if self.version == 3:
            assert self.dll.fmi3EnterInitializationMode(self.instance, False, 0.0, 0.0, False, 0.0) == OK
            return self.dll.fmi3ExitInitializationMode(self.instance)
        assert self.dll.fmi2SetupExperiment(self.instance, False, 0.0, 0.0, False, 0.0) == OK
        assert self.dll.fmi2EnterInitializationMode(self.instance) == OK
        return self.dll.fmi2ExitInitializationMode(self.instance)

    def initialize(self) -> None:
        assert self.enter_and_exit_initialization() == OK

    def set_named(self, **values: float) -> None:
        for name, value in values.items():
            assert self.set(self.vr[name], value) == OK, name

    def logged(self, text: str) -> bool:
        """Whether a message since the last call holds `text` (the messages are then forgotten)."""
        found = any(text in m for m in self.messages)
        self.messages.clear()
        return found

    def close(self) -> None:
        self.fmu.freeInstance()


def _raw(model: str, version: int) -> RawFmu:
    return RawFmu(find_fmu(model, version), version)


@pytest.fixture(params=[(model, version) for model in ROBOT_MODELS for version in (2, 3)],
                ids=lambda p: f"{p[0]}-fmi{p[1]}")
def raw(request, built_fmus):
    fmu = _raw(*request.param)
    yield fmu
    fmu.close()


@pytest.fixture(params=[2, 3], ids=lambda v: f"fmi{v}")
def raw_tendril(request, built_fmus):
    fmu = _raw("Tendril", request.param)
    yield fmu
    fmu.close()


def test_do_step_before_initialisation(raw):
    assert raw.do_step(0.0, 1e-3) == ERROR
    raw.initialize()
    assert raw.do_step(0.0, 1e-3) == OK  # the instance is still usable


def test_wrong_value_reference(raw):
    raw.initialize()
    assert raw.get(100000)[0] == ERROR
    assert raw.set(100000, 1.0) == ERROR
    assert raw.get(raw.vr[raw.profile.state])[0] == OK


def test_negative_or_zero_step(raw):
    raw.initialize()
    assert raw.do_step(0.0, -1e-3) == ERROR
    assert raw.do_step(0.0, 0.0) == ERROR
    assert raw.do_step(0.0, float("nan")) == ERROR
    assert raw.do_step(0.0, 1e-3) == OK


def test_step_from_the_wrong_time(raw):
    raw.initialize()
    assert raw.do_step(0.5, 1e-3) == ERROR


def test_fixed_parameter_after_initialisation(raw):
    name, (first, second) = raw.profile.fixed, raw.profile.fixed_values
    assert raw.set(raw.vr[name], first) == OK
    raw.initialize()
    assert raw.set(raw.vr[name], second) == ERROR
    assert raw.get(raw.vr[name]) == (OK, first)
    assert raw.set(raw.vr[raw.profile.command], raw.profile.command_value) == OK  # inputs stay writable


def test_outputs_and_time_cannot_be_set(raw):
    raw.initialize()
    assert raw.set(raw.vr[raw.profile.state], 1.0) == ERROR
    assert raw.set(raw.vr["time"], 1.0) == ERROR


def test_invalid_parameters_refuse_initialisation(raw):
    name, reason = raw.profile.positive
    assert raw.set(raw.vr[name], 0.0) == OK  # inside the declared [0, inf]; model_prepare wants it > 0
    if raw.version == 3:
        assert raw.dll.fmi3EnterInitializationMode(raw.instance, False, 0.0, 0.0, False, 0.0) == OK
        assert raw.dll.fmi3ExitInitializationMode(raw.instance) == ERROR
        assert any(reason in m for m in raw.messages)
    else:
        assert raw.dll.fmi2EnterInitializationMode(raw.instance) == OK
        assert raw.dll.fmi2ExitInitializationMode(raw.instance) == ERROR


def test_non_finite_state_ends_the_run_with_an_error(raw_tendril):
    # Inputs inside their ranges can still drive the state out of the model's domain: the largest tap held for
    # 50 ms bends the Tendril's rod towards |theta| = 2 pi, where M(theta) loses rank (MODELS.md §2). (The
    # OctArm's largest tap keeps every muscle inside its braid: its domain is left only from a start pose, which
    # model_prepare refuses, tests/test_octarm_physics.py.)
    raw = raw_tendril
    raw.set_named(pulse_1_onset=0.01, pulse_1_peak=20.0, pulse_1_duration=0.05, pulse_1_shape=1.0)
    raw.initialize()
    t, status = 0.0, OK
    while status == OK and t < 0.5:
        status = raw.do_step(t, 1e-3)
        t += 1e-3
    assert status == ERROR and t < 0.5
    assert raw.logged("became non-finite")
    assert raw.set(raw.vr["pulse_1_peak"], 1.0) == ERROR  # stays in the error state
    assert raw.do_step(1e-3, 1e-3) == ERROR
    assert raw.logged("not allowed in error")


def test_fmu_state_round_trip(raw):
    raw.set_named(**raw.profile.moving_start)
    raw.initialize()
    raw.set(raw.vr[raw.profile.command], raw.profile.command_value)
    for n in range(20):
        assert raw.do_step(n * 1e-3, 1e-3) == OK
    state = ctypes.c_void_p()
    prefix = "fmi3" if raw.version == 3 else "fmi2"
    suffix = "FMUState" if raw.version == 3 else "FMUstate"
    assert getattr(raw.dll, f"{prefix}Get{suffix}")(raw.instance, ctypes.byref(state)) == OK
    size = ctypes.c_size_t()
    assert getattr(raw.dll, f"{prefix}Serialized{suffix}Size")(raw.instance, state, ctypes.byref(size)) == OK
    byte = ctypes.c_uint8 if raw.version == 3 else ctypes.c_char  # fmi3Byte / fmi2Byte as fmpy declares them
    blob = (byte * size.value)()
    assert getattr(raw.dll, f"{prefix}Serialize{suffix}")(raw.instance, state, blob, size) == OK
    later = [raw.do_step((20 + n) * 1e-3, 1e-3) for n in range(30)]
    assert set(later) == {OK}
    expected = raw.get(raw.vr[raw.profile.state])[1]
    restored = ctypes.c_void_p()
    deserialize = getattr(raw.dll, f"{prefix}{'Deserialize' if raw.version == 3 else 'DeSerialize'}{suffix}")
    assert deserialize(raw.instance, blob, size, ctypes.byref(restored)) == OK
    assert getattr(raw.dll, f"{prefix}Set{suffix}")(raw.instance, restored) == OK
    for n in range(30):
        assert raw.do_step((20 + n) * 1e-3, 1e-3) == OK
    assert raw.get(raw.vr[raw.profile.state])[1] == expected
    assert deserialize(raw.instance, blob, ctypes.c_size_t(size.value - 1), ctypes.byref(restored)) == ERROR
    for handle in (state, restored):
        assert getattr(raw.dll, f"{prefix}Free{suffix}")(raw.instance, ctypes.byref(handle)) == OK


# --- the layer refuses what it cannot do (issue 10) ---------------------------------------------------------------

@pytest.mark.parametrize("substep", [1e-300, 1e-12, 9.9e-8, 0.0, -1e-4])
def test_substep_below_the_bound_is_refused(raw, substep):
    assert raw.set(raw.vr["substep"], substep) == ERROR  # the declared range [1e-7, inf]
    assert raw.logged(f"SetFloat64 substep = {substep:g}: outside its declared range [1e-07, inf]")
    raw.initialize()


def test_smallest_substep_is_accepted(raw):
    raw.set_named(substep=1e-7)
    raw.initialize()
    assert raw.do_step(0.0, 1e-3) == OK  # 10 000 substeps


def test_non_finite_parameter_refuses_initialisation(raw):
    for name, value in raw.profile.non_finite_parameters:
        fmu = _raw(raw.profile.model, raw.version)
        try:
            fmu.set_named(**{name: value})
            assert fmu.enter_and_exit_initialization() == ERROR
            assert fmu.logged(f"invalid parameters: {name} = {value:g} is not finite"), name
        finally:
            fmu.close()


def test_step_needing_more_than_100000_substeps_is_an_error(raw):
    raw.initialize()
    assert raw.do_step(0.0, 10.001) == ERROR  # 100 010 substeps of the default 1e-4 s
    assert raw.logged("a step of 10.001 s needs 100010 substeps of substep = 0.0001 s, more than the 100000 allowed")
    for huge in (1e3, 1e300):
        assert raw.do_step(0.0, huge) == ERROR
        assert raw.logged("more than the 100000 allowed")
    assert raw.get(raw.vr["time"]) == (OK, 0.0)  # nothing happened
    assert raw.do_step(0.0, 1e-3) == OK


def test_step_of_exactly_100000_substeps_is_taken(raw):
    raw.set_named(substep=1e-5)
    raw.initialize()
    assert raw.do_step(0.0, 1.0) == OK
    assert raw.get(raw.vr["time"]) == (OK, 1.0)


def test_substep_count_is_bounded_for_the_smallest_substep(raw):
    """substep 1e-12 simulated 0.008 s in 120 s; at the smallest substep a step is still bounded."""
    raw.set_named(substep=1e-7)
    raw.initialize()
    assert raw.do_step(0.0, 0.5) == ERROR  # 5e6 substeps
    assert raw.logged("needs 5e+06 substeps")


@pytest.mark.parametrize("name, value", [("command", math.nan), ("command", -math.inf), ("pulse_1_onset", math.inf),
                                         ("obstacle_1_d", math.nan), ("sphere_1_radius", math.inf),
                                         ("pulse_1_duration", math.inf)])
def test_non_finite_input_makes_the_step_an_error(raw, name, value):
    name = raw.profile.command if name == "command" else name
    raw.set_named(pulse_1_duration=0.01)
    raw.initialize()
    assert raw.do_step(0.0, 1e-3) == OK
    before = raw.get(raw.vr[raw.profile.state])
    raw.set_named(**{name: value})
    assert raw.do_step(1e-3, 1e-3) == ERROR
    assert raw.logged(f"DoStep: input {name} = {value:g} is not finite")
    assert raw.get(raw.vr[raw.profile.state]) == before and raw.get(raw.vr["time"]) == (OK, 1e-3)
    raw.set_named(**{name: raw.start[name]})  # a finite value again: the run goes on
    assert raw.do_step(1e-3, 1e-3) == OK


@pytest.mark.parametrize("shape", [0.5, 1e-9, 0.999])
def test_pulse_shape_other_than_0_or_1_is_an_error_while_the_pulse_is_active(raw, shape):
    raw.set_named(pulse_1_shape=shape)  # no pulse (duration 0): the shape is not used, and not checked
    raw.initialize()
    assert raw.do_step(0.0, 1e-3) == OK
    raw.set_named(pulse_1_onset=0.5, pulse_1_duration=0.01, pulse_1_peak=1.0)
    assert raw.do_step(1e-3, 1e-3) == ERROR
    assert raw.logged(f"DoStep: input pulse_1_shape = {shape:g} must be 0 (half-sine) or 1 (rectangle) while "
                      "pulse_1_duration > 0")
    for valid in (0.0, 1.0):
        raw.set_named(pulse_1_shape=valid)
        assert raw.do_step(1e-3 + valid * 1e-3, 1e-3) == OK


def test_pulse_shape_is_checked_for_any_model(probe_fmu_dir, monkeypatch):
    """The layer finds pulse_<j>_shape by its interface name: the Probe (no code of its own for it) refuses too."""
    monkeypatch.setenv("HARNESS_FMU_PATH", str(probe_fmu_dir))
    for version in (3, 2):
        fmu = RawFmu(find_fmu("Probe", version), version)
        try:
            fmu.set_named(pulse_1_duration=0.01, pulse_1_shape=0.25)
            fmu.initialize()
            assert fmu.do_step(0.0, 1e-3) == ERROR
            assert fmu.logged("pulse_1_shape = 0.25 must be 0 (half-sine) or 1 (rectangle)")
        finally:
            fmu.close()


def _declared_ranges(path) -> dict[str, tuple[float, float]]:
    """The model description's min/max, read here with fmpy (not the rig's reader)."""
    return {v.name: (-math.inf if v.min is None else float(v.min), math.inf if v.max is None else float(v.max))
            for v in read_model_description(str(path)).modelVariables if v.min is not None or v.max is not None}


@pytest.mark.parametrize("model", ROBOT_MODELS)
def test_the_interface_inputs_declare_their_ranges(built_fmus, model):
    profile = PROFILES[model]
    for path in (find_fmu(model, 3), find_fmu(model, 2)):
        ranges = _declared_ranges(path)
        assert ranges["pulse_1_peak"] == (0.0, profile.max_pulse_peak) and ranges["pulse_1_shape"] == (0.0, 1.0)
        assert ranges["pulse_1_duration"] == (0.0, math.inf)
        half_spaces, spheres = profile.slots
        for k in range(1, half_spaces + 1):
            assert ranges[f"obstacle_{k}_stiffness"] == (0.0, 1e6) and ranges[f"obstacle_{k}_damping"][0] == 0.0
        for k in range(1, spheres + 1):
            assert ranges[f"sphere_{k}_radius"] == (0.0, math.inf) and ranges[f"sphere_{k}_stiffness"] == (0.0, 1e6)
        assert ranges["substep"] == (1e-7, math.inf) and ranges["contact_exponent"] == (1.0, math.inf)
        assert all(math.isfinite(bound) for name in profile.bounded_parameters for bound in ranges[name])
        assert not set(profile.unbounded_inputs) & set(ranges) and profile.state not in ranges


@pytest.mark.parametrize("name, value", [("pulse_1_peak", "above"), ("pulse_1_peak", math.inf),
                                         ("pulse_1_peak", -0.1), ("pulse_1_shape", 2.0), ("pulse_1_shape", math.nan),
                                         ("obstacle_last_stiffness", 1.5e6), ("sphere_2_radius", -1.0),
                                         ("sphere_1_damping", -0.3), ("pulse_1_duration", -1e-3)])
def test_a_value_outside_its_declared_range_is_refused_when_set(raw, name, value):
    value = raw.profile.max_pulse_peak * (1 + 1e-7) if value == "above" else value
    name = name.replace("obstacle_last", f"obstacle_{raw.profile.slots[0]}")
    raw.initialize()
    assert raw.do_step(0.0, 1e-3) == OK
    before = raw.get(raw.vr[name])
    assert raw.set(raw.vr[name], value) == ERROR
    assert raw.logged(f"SetFloat64 {name} = {value:g}: outside its declared range")
    assert raw.get(raw.vr[name]) == before
    assert raw.do_step(1e-3, 1e-3) == OK


def test_a_parameter_outside_its_declared_range_is_refused_when_set(raw):
    for name, value in raw.profile.out_of_range_parameters:
        assert raw.set(raw.vr[name], value) == ERROR
        assert raw.logged(f"SetFloat64 {name} = {value:g}: outside its declared range"), name
    raw.initialize()  # the start values stayed


def test_the_bounds_themselves_are_inside(raw):
    ranges = _declared_ranges(find_fmu(raw.profile.model, raw.version))
    for name in ("pulse_1_peak", "obstacle_1_stiffness", "pulse_1_shape", *raw.profile.bounded_parameters):
        for bound in ranges[name]:
            assert raw.set(raw.vr[name], bound) == OK, (name, bound)


def test_non_finite_step_arguments_are_errors(raw):
    raw.initialize()
    assert raw.do_step(0.0, math.inf) == ERROR
    assert raw.logged("step size inf must be positive and finite")
    assert raw.do_step(math.nan, 1e-3) == ERROR
    assert raw.logged("differs from the FMU's time")
    assert raw.do_step(0.0, 1e-3) == OK


@pytest.mark.parametrize("model", ROBOT_MODELS)
def test_refused_steps_change_nothing(built_fmus, model):
    """A run interleaved with refused steps (too many substeps, a NaN input, a bad shape) and a refused set is
    bit-identical to the same run without them."""
    profile = PROFILES[model]
    for path, version in ((find_fmu(model, 3), 3), (find_fmu(model, 2), 2)):
        runs = []
        for with_refusals in (False, True):
            fmu = RawFmu(path, version)
            try:
                fmu.set_named(**profile.moving_start, pulse_1_onset=0.0105, pulse_1_duration=0.02, pulse_1_peak=0.5,
                              pulse_1_dir_y=1.0, obstacle_1_nx=-1.0, obstacle_1_d=-0.25)
                fmu.initialize()
                names = profile.swing_outputs
                rows = []
                for n in range(60):
                    if with_refusals and n % 7 == 3:
                        assert fmu.do_step(n * 1e-3, 11.0) == ERROR
                        fmu.set_named(**{profile.command: math.nan})
                        assert fmu.do_step(n * 1e-3, 1e-3) == ERROR
                        fmu.set_named(**{profile.command: 0.0}, pulse_1_shape=0.5)
                        assert fmu.do_step(n * 1e-3, 1e-3) == ERROR
                        assert fmu.set(fmu.vr["pulse_1_peak"], 1e3) == ERROR
                        fmu.set_named(pulse_1_shape=0.0)
                    assert fmu.do_step(n * 1e-3, 1e-3) == OK
                    rows.append([fmu.get(fmu.vr[name])[1] for name in names])
                runs.append(rows)
            finally:
                fmu.close()
        assert runs[0] == runs[1]
