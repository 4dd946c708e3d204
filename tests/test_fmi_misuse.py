"""FMI misuse answers with an error status and a log message, never a crash: raw library calls, no fmpy guards."""
from __future__ import annotations

import ctypes

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

OK, ERROR = 0, 3


class RawFmu:
    """An instantiated FMU whose library functions are called directly, statuses returned unchecked."""

    def __init__(self, path, version: int):
        md = read_model_description(str(path))
        cls = FMU3Slave if version == 3 else FMU2Slave
        self.version = version
        self.messages: list[str] = []
        self.fmu = cls(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier="Tendril",
                       instanceName="misuse")
        if version == 3:
            self.fmu.instantiate(logMessage=lambda env, status, cat, msg: self.messages.append(msg.decode()))
        else:
            self.fmu.instantiate()  # fmpy's default logger prints; statuses are what is checked here
        self.dll, self.instance = self.fmu.dll, self.fmu.component
        self.vr = {v.name: v.valueReference for v in md.modelVariables}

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

    def initialize(self) -> None:
        if self.version == 3:
            assert self.dll.fmi3EnterInitializationMode(self.instance, False, 0.0, 0.0, False, 0.0) == OK
            assert self.dll.fmi3ExitInitializationMode(self.instance) == OK
        else:
            assert self.dll.fmi2SetupExperiment(self.instance, False, 0.0, 0.0, False, 0.0) == OK
            assert self.dll.fmi2EnterInitializationMode(self.instance) == OK
            assert self.dll.fmi2ExitInitializationMode(self.instance) == OK

    def close(self) -> None:
        self.fmu.freeInstance()


@pytest.fixture(params=[2, 3])
def raw(request, tendril_fmu, tendril_fmu2):
    fmu = RawFmu(tendril_fmu if request.param == 3 else tendril_fmu2, request.param)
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
    assert raw.get(raw.vr["theta_x"])[0] == OK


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
    assert raw.set(raw.vr["EI"], 0.12) == OK
    raw.initialize()
    assert raw.set(raw.vr["EI"], 0.10) == ERROR
    assert raw.get(raw.vr["EI"]) == (OK, 0.12)
    assert raw.set(raw.vr["u_cmd_1"], 0.001) == OK  # inputs stay writable


def test_outputs_and_time_cannot_be_set(raw):
    raw.initialize()
    assert raw.set(raw.vr["theta_x"], 1.0) == ERROR
    assert raw.set(raw.vr["time"], 1.0) == ERROR


def test_invalid_parameters_refuse_initialisation(raw):
    assert raw.set(raw.vr["m_tip"], -1.0) == OK
    if raw.version == 3:
        assert raw.dll.fmi3EnterInitializationMode(raw.instance, False, 0.0, 0.0, False, 0.0) == OK
        assert raw.dll.fmi3ExitInitializationMode(raw.instance) == ERROR
        assert any("m_tip must be positive" in m for m in raw.messages)
    else:
        assert raw.dll.fmi2EnterInitializationMode(raw.instance) == OK
        assert raw.dll.fmi2ExitInitializationMode(raw.instance) == ERROR


def test_non_finite_state_ends_the_run_with_an_error(raw):
    raw.set(raw.vr["T_cmd_1"], float("inf"))
    raw.set(raw.vr["pulse_1_peak"], float("nan"))
    raw.set(raw.vr["pulse_1_duration"], 0.01)
    raw.initialize()
    assert raw.do_step(0.0, 1e-3) == ERROR
    assert raw.do_step(1e-3, 1e-3) == ERROR  # stays in the error state
    if raw.version == 3:
        assert any("non-finite" in m for m in raw.messages)


def test_fmu_state_round_trip(raw):
    raw.initialize()
    raw.set(raw.vr["T_cmd_1"], 9.0)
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
    expected = raw.get(raw.vr["theta_x"])[1]
    restored = ctypes.c_void_p()
    deserialize = getattr(raw.dll, f"{prefix}{'Deserialize' if raw.version == 3 else 'DeSerialize'}{suffix}")
    assert deserialize(raw.instance, blob, size, ctypes.byref(restored)) == OK
    assert getattr(raw.dll, f"{prefix}Set{suffix}")(raw.instance, restored) == OK
    for n in range(30):
        assert raw.do_step((20 + n) * 1e-3, 1e-3) == OK
    assert raw.get(raw.vr["theta_x"])[1] == expected
    assert deserialize(raw.instance, blob, ctypes.c_size_t(size.value - 1), ctypes.byref(restored)) == ERROR
    for handle in (state, restored):
        assert getattr(raw.dll, f"{prefix}Free{suffix}")(raw.instance, ctypes.byref(handle)) == OK
