"""A plant FMU as the rig drives it: load once, set parameters by name, step, read and write variables, reset.

The hot path (`Binding.step`) calls the FMI set/doStep/get functions of the loaded library directly with
value-reference arrays and value buffers allocated once; fmpy's convenience getters allocate on every call.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
from collections import deque
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback
from fmpy import calloc, free

from harness import _kernel

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
PROJECT_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_FMU_DIR = PROJECT_ROOT / "build" / "fmus"


class FMUError(RuntimeError):
    """An FMI call returned Discard, Error or Fatal; the message names the FMU, the call and the time."""


class PlantConfigError(ValueError):
    """A variable name or value the plant cannot take (bad input, not a simulation fault)."""


@dataclass(frozen=True)
class VariableSpec:
    name: str
    value_reference: int
    causality: str
    variability: str
    unit: str
    start: float | None
    description: str
    minimum: float | None = None          # the declared range (FMI min/max, inclusive); None: no bound
    maximum: float | None = None

    def outside(self, value: float) -> bool:
        """Whether a value lies outside the declared range (NaN always does)."""
        low = -math.inf if self.minimum is None else self.minimum
        high = math.inf if self.maximum is None else self.maximum
        return not low <= value <= high

    def range_text(self) -> str:
        low = "-inf" if self.minimum is None else f"{self.minimum:g}"
        high = "inf" if self.maximum is None else f"{self.maximum:g}"
        unit = "" if self.unit == "1" else f" {self.unit}"
        return f"[{low}, {high}]{unit}"


def fmu_search_path() -> list[Path]:
    """Folders searched for FMUs: HARNESS_FMU_PATH (os.pathsep-separated) first, then build/fmus of the project."""
    extra = [Path(p) for p in os.environ.get("HARNESS_FMU_PATH", "").split(os.pathsep) if p]
    return extra + [DEFAULT_FMU_DIR]


def find_fmu(model_name: str, fmi_version: int = 3) -> Path:
    """Path of the FMU of `model_name` for FMI `fmi_version` (2 or 3)."""
    if fmi_version not in (2, 3):
        raise PlantConfigError(f"fmi_version must be 2 or 3, not {fmi_version!r}")
    for folder in fmu_search_path():
        for candidate in (folder / f"fmi{fmi_version}" / f"{model_name}.fmu", folder / f"{model_name}.fmu"):
            if candidate.is_file() and _fmi_major(candidate) == fmi_version:
                return candidate
    searched = ", ".join(str(p) for p in fmu_search_path())
    raise FileNotFoundError(
        f"no FMI {fmi_version} FMU named {model_name}.fmu in {searched} (build it with `harness fmus build`)"
    )


def _fmi_major(path: Path) -> int:
    return int(read_model_description(str(path), validate=False).fmiVersion.split(".")[0])


@lru_cache(maxsize=16)
def _variables_of(path: str, mtime_ns: int) -> dict[str, "VariableSpec"]:
    return {v.name: _spec(v) for v in read_model_description(path, validate=False).modelVariables}


def read_variables(path: str | Path) -> dict[str, "VariableSpec"]:
    """The FMU's variables by name, from its model description (cached per file version)."""
    path = Path(path)
    return _variables_of(str(path), path.stat().st_mtime_ns)


class _Api:
    """The raw library functions of one FMI version with their argument conventions."""

    def __init__(self, dll: ctypes.CDLL, fmi_version: int):
        self.fmi_version = fmi_version
        prefix = "fmi3" if fmi_version == 3 else "fmi2"
        self.get = getattr(dll, f"{prefix}GetFloat64" if fmi_version == 3 else "fmi2GetReal")
        self.set = getattr(dll, f"{prefix}SetFloat64" if fmi_version == 3 else "fmi2SetReal")
        self.do_step = getattr(dll, f"{prefix}DoStep")
        self.get_name = "fmi3GetFloat64" if fmi_version == 3 else "fmi2GetReal"
        self.set_name = "fmi3SetFloat64" if fmi_version == 3 else "fmi2SetReal"
        self.do_step_name = f"{prefix}DoStep"


class Binding:
    """Preallocated buffers for one fixed set of inputs and outputs: write `inputs[i]`, call `step`, read `outputs[i]`."""

    def __init__(self, plant: "Plant", inputs: Sequence[str], outputs: Sequence[str]):
        self.plant = plant
        self.input_names = tuple(inputs)
        self.output_names = tuple(outputs)
        self.input_index = {name: i for i, name in enumerate(self.input_names)}
        self.output_index = {name: i for i, name in enumerate(self.output_names)}
        self._in_vrs = plant._vr_array(self.input_names, writable=True)
        self._out_vrs = plant._vr_array(self.output_names, writable=False)
        self.inputs = (ctypes.c_double * len(self.input_names))()
        self.outputs = (ctypes.c_double * len(self.output_names))()
        self._n_in = len(self.input_names)
        self._n_out = len(self.output_names)
        for i, name in enumerate(self.input_names):
            self.inputs[i] = plant.get(name)
        self.refresh_outputs()
        api = plant._api
        address = (lambda function: ctypes.cast(function, ctypes.c_void_p).value)
        self._compiled = _kernel.PlantStep(
            api.fmi_version, address(api.set), address(api.do_step), address(api.get),
            ctypes.addressof(self._in_vrs), ctypes.addressof(self.inputs), self._n_in,
            ctypes.addressof(self._out_vrs), ctypes.addressof(self.outputs), self._n_out,
            (plant._api, self._in_vrs, self.inputs, self._out_vrs, self.outputs)).step
        self._stage_names = (api.set_name, api.do_step_name, api.get_name)

    @property
    def inputs_address(self) -> int:
        """Where the input buffer is, for compiled writers (they keep this binding alive)."""
        return ctypes.addressof(self.inputs)

    @property
    def outputs_address(self) -> int:
        """Where the output buffer is, for compiled readers (they keep this binding alive)."""
        return ctypes.addressof(self.outputs)

    def refresh_outputs(self) -> None:
        """Read the outputs as they are now (e.g. right after initialisation, before the first step)."""
        api = self.plant._api
        status = api.get(self.plant._instance, self._out_vrs, self._n_out, self.outputs, self._n_out) \
            if api.fmi_version == 3 else api.get(self.plant._instance, self._out_vrs, self._n_out, self.outputs)
        if status > 1:
            self.plant._raise(api.get_name, status, self.plant.time)

    def step(self, t: float, h: float) -> None:
        """Write the inputs, advance the plant from t by h, read the outputs: one compiled call through the FMU's
        function pointers (harness/kernel/plant_step.c); `reference_step` is the same in ctypes."""
        plant = self.plant
        status, stage = self._compiled(plant._instance, t, h)
        if status > 1:
            if stage == 2:
                plant.time = t + h
            plant._raise(self._stage_names[stage], status, t + h if stage == 2 else t)
        plant.time = t + h

    def reference_step(self, t: float, h: float) -> None:
        """`step` in ctypes: three calls (the path the compiled step is held to)."""
        plant = self.plant
        api = plant._api
        instance = plant._instance
        if self._n_in:
            status = api.set(instance, self._in_vrs, self._n_in, self.inputs, self._n_in) if api.fmi_version == 3 \
                else api.set(instance, self._in_vrs, self._n_in, self.inputs)
            if status > 1:
                plant._raise(api.set_name, status, t)
        plant.do_step(t, h)
        status = api.get(instance, self._out_vrs, self._n_out, self.outputs, self._n_out) if api.fmi_version == 3 \
            else api.get(instance, self._out_vrs, self._n_out, self.outputs)
        if status > 1:
            plant._raise(api.get_name, status, t + h)


class Plant:
    """One instance of a plant FMU (FMI 2.0 or 3.0 co-simulation), loaded once and reusable across runs via reset()."""

    def __init__(self, path: str | Path, instance_name: str = "plant", log_limit: int = 50):
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: no such FMU")
        self.model_description = read_model_description(str(self.path), validate=False)
        self.model_name = self.model_description.modelName
        self.fmi_version = int(self.model_description.fmiVersion.split(".")[0])
        self.variables = {v.name: _spec(v) for v in self.model_description.modelVariables}
        self.messages: deque[str] = deque(maxlen=log_limit)
        self._unzipdir = extract(str(self.path))
        self._fmu = self._instantiate(instance_name)
        self._api = _Api(self._fmu.dll, self.fmi_version)
        self._instance = self._fmu.component
        self._setup_fast_step()
        self._scalar_vr = (ctypes.c_uint32 * 1)()
        self._scalar_value = (ctypes.c_double * 1)()
        self.initialized = False
        self.time = 0.0

    # --- lifecycle -------------------------------------------------------------------------------------------

    def _instantiate(self, instance_name: str):
        md = self.model_description
        common = dict(guid=md.guid, unzipDirectory=self._unzipdir, instanceName=instance_name)
        if self.fmi_version == 3:
            fmu = FMU3Slave(modelIdentifier=md.coSimulation.modelIdentifier, **common)
            fmu.instantiate(logMessage=self._log_fmi3)
        else:
            fmu = FMU2Slave(modelIdentifier=md.coSimulation.modelIdentifier, **common)
            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log_fmi2)
            self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            fmu.instantiate(callbacks=self._callbacks)
        return fmu

    def _log_fmi3(self, environment, status, category, message) -> None:
        self._record(status, category, message)

    def _log_fmi2(self, environment, instance_name, status, category, message) -> None:
        self._record(status, category, message)

    def _record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace")
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        self.messages.append(f"[{label}] {text}")

    def initialize(self, start_time: float = 0.0) -> None:
        """Enter and leave initialisation mode: parameters are fixed from here until reset()."""
        self._guard(lambda: self._enter_initialization(start_time), "EnterInitializationMode", start_time)
        self._guard(self._fmu.exitInitializationMode, "ExitInitializationMode", start_time)
        self.initialized = True
        self.time = start_time

    def _enter_initialization(self, start_time: float) -> None:
        if self.fmi_version == 3:
            self._fmu.enterInitializationMode(startTime=start_time)
        else:
            self._fmu.setupExperiment(startTime=start_time)
            self._fmu.enterInitializationMode()

    def reset(self) -> None:
        """Back to the instantiated state with start values: set parameters again, then initialize()."""
        self._guard(self._fmu.reset, "Reset", self.time)
        self.initialized = False
        self.time = 0.0

    def close(self) -> None:
        if self._fmu is None:
            return
        try:
            if self.initialized:
                self._fmu.terminate()
        except Exception:
            pass  # terminating a failed instance may itself fail; freeing it is what matters
        self._fmu.freeInstance()
        self._fmu = None
        shutil.rmtree(self._unzipdir, ignore_errors=True)

    def __enter__(self) -> "Plant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- variables -------------------------------------------------------------------------------------------

    def spec(self, name: str) -> VariableSpec:
        try:
            return self.variables[name]
        except KeyError:
            raise PlantConfigError(f"{self.model_name} has no variable {name!r}") from None

    def names(self, causality: str) -> list[str]:
        """Variable names of one causality ('parameter', 'input', 'output'), in value-reference order."""
        return [v.name for v in sorted(self.variables.values(), key=lambda v: v.value_reference)
                if v.causality == causality]

    def _vr_array(self, names: Iterable[str], writable: bool):
        names = list(names)
        specs = [self.spec(n) for n in names]
        if writable:
            for s in specs:
                if s.causality not in ("parameter", "input"):
                    raise PlantConfigError(f"{self.model_name}.{s.name} is an {s.causality} and cannot be written")
        return (ctypes.c_uint32 * len(specs))(*[s.value_reference for s in specs])

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Set parameters by name (before initialize())."""
        for name in values:
            if self.spec(name).causality != "parameter":
                raise PlantConfigError(f"{self.model_name}.{name} is not a parameter")
        self._set_many(values)

    def set_inputs(self, values: Mapping[str, float]) -> None:
        """Set inputs by name (any time before the next step)."""
        for name in values:
            if self.spec(name).causality != "input":
                raise PlantConfigError(f"{self.model_name}.{name} is not an input")
        self._set_many(values)

    def set(self, name: str, value: float) -> None:
        self._set_many({name: value})

    def _set_many(self, values: Mapping[str, float]) -> None:
        if not values:
            return
        vrs = self._vr_array(values.keys(), writable=True)
        buffer = (ctypes.c_double * len(values))(*[float(v) for v in values.values()])
        status = self._api.set(self._instance, vrs, len(values), buffer, len(values)) if self.fmi_version == 3 \
            else self._api.set(self._instance, vrs, len(values), buffer)
        if status > 1:
            self._raise(self._api.set_name, status, self.time, detail=", ".join(values))

    def get(self, name: str) -> float:
        self._scalar_vr[0] = self.spec(name).value_reference
        status = self._api.get(self._instance, self._scalar_vr, 1, self._scalar_value, 1) if self.fmi_version == 3 \
            else self._api.get(self._instance, self._scalar_vr, 1, self._scalar_value)
        if status > 1:
            self._raise(self._api.get_name, status, self.time, detail=name)
        return self._scalar_value[0]

    def get_many(self, names: Sequence[str]) -> list[float]:
        vrs = self._vr_array(names, writable=False)
        buffer = (ctypes.c_double * len(names))()
        status = self._api.get(self._instance, vrs, len(names), buffer, len(names)) if self.fmi_version == 3 \
            else self._api.get(self._instance, vrs, len(names), buffer)
        if status > 1:
            self._raise(self._api.get_name, status, self.time)
        return list(buffer)

    def bind(self, inputs: Sequence[str], outputs: Sequence[str]) -> Binding:
        """Preallocated buffers for the hot loop (see Binding)."""
        return Binding(self, inputs, outputs)

    # --- stepping --------------------------------------------------------------------------------------------

    def _setup_fast_step(self) -> None:
        if self.fmi_version == 3:
            self._flags = [ctypes.c_bool() for _ in range(3)]
            self._last_time = ctypes.c_double()
            self._step_refs = tuple(ctypes.byref(f) for f in self._flags) + (ctypes.byref(self._last_time),)

    def do_step(self, t: float, h: float) -> None:
        """Advance the plant from t (s) by h (s)."""
        if self.fmi_version == 3:
            status = self._api.do_step(self._instance, t, h, True, *self._step_refs)
        else:
            status = self._api.do_step(self._instance, t, h, True)
        if status > 1:
            self._raise(self._api.do_step_name, status, t)
        self.time = t + h

    # --- errors ----------------------------------------------------------------------------------------------

    def _guard(self, call, name: str, t: float) -> None:
        try:
            call()
        except Exception as error:  # fmpy raises its own exception type for non-OK statuses
            raise FMUError(f"{self.model_name}: {name} at t = {t:.6f} s failed: {self._last_message() or error}") \
                from None

    def _last_message(self) -> str:
        return self.messages[-1] if self.messages else ""

    def _raise(self, call: str, status: int, t: float, detail: str = "") -> None:
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        where = f" ({detail})" if detail else ""
        raise FMUError(f"{self.model_name}: {call}{where} at t = {t:.6f} s returned {label}: {self._last_message()}")


def _spec(variable) -> VariableSpec:
    start = None if variable.start is None else float(variable.start)
    unit = variable.unit or (variable.declaredType.unit if variable.declaredType is not None else None) or "1"
    bounds = [None if bound is None else float(bound) for bound in (variable.min, variable.max)]
    return VariableSpec(variable.name, int(variable.valueReference), variable.causality, variable.variability,
                        unit, start, variable.description or "", *bounds)
