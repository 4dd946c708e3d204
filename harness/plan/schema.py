"""The test-plan schema (DESIGN.md §3), in code: pydantic models with defaults that make a short plan complete,
exported as JSON Schema by `harness plan schema`. SI floats throughout, finite and strictly typed; unknown keys
are errors."""
from __future__ import annotations

import math
import re
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, field_validator, model_validator

from harness.obstacles import OBSTACLE_KINDS
from harness.obstacles.plate import PlateImpact
from harness.plan.fields import PLAN_MODEL, Strict, Vector3, non_finite, unit_vector

OPS = ("<", "<=", "==", ">=", ">")
GoalValue = Union[float, list[float], str]
#: CAN bitrates a lockstep bus takes [bit/s]: ISO 11898's nominal range; an FD data phase up to CAN SIC XL's.
NOMINAL_BITRATES, DATA_BITRATES = (10_000, 1_000_000), (10_000, 20_000_000)


class PlanSection(Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", description="plan name (also its output folder)")
    plant: str = Field(pattern=r"^[a-z][a-z0-9_]*$",
                       description="robot name: its description fixtures/robots/<plant>.toml (or HARNESS_ROBOT_PATH)")
    duration: float = Field(gt=0.0, le=3600.0, description="simulated seconds")
    step: float = Field(0.001, ge=1e-6, le=0.01, description="communication step h [s] (virtual time counts ns)")
    seed: int = Field(0, ge=0, lt=2**64, description="seeds every random stream (with the stream's own name)")
    tags: list[str] = Field(default_factory=list, description="pytest markers; `slow` plans run on request")
    dut_phase: float = Field(0.0005, ge=1e-9, description="when the DUT steps within a step [s]")
    window: float = Field(0.1, gt=0.0, description="W: a detection within [onset, onset + W] is a true positive [s]")
    baseline: bool = Field(False, description="also run without impacts and obstacles (a no-contact baseline)")
    bitrate: int | None = Field(None, ge=NOMINAL_BITRATES[0], le=NOMINAL_BITRATES[1],
                                description="main-bus (nominal) bitrate of the lockstep bus [bit/s]; default: the "
                                            "robot's")
    data_bitrate: int | None = Field(None, ge=DATA_BITRATES[0], le=DATA_BITRATES[1],
                                     description="CAN FD data-phase bitrate [bit/s]; default: the robot's (none: "
                                                 "classic CAN)")
    exact_stuffing: bool = Field(True, description="exact stuff bits (True) or the worst case (fast mode)")
    mode: Literal["lockstep", "realtime"] = Field(
        "lockstep", description="lockstep: virtual time, the rig waits for the DUT (CI); realtime: steps paced by "
                                "the wall clock, the rig never waits (acceptance runs; `harness run --realtime`)")

    @model_validator(mode="after")
    def _phase_inside_step(self) -> "PlanSection":
        if not self.dut_phase < self.step:
            raise ValueError(f"dut_phase {self.dut_phase} must lie inside the step {self.step}")
        steps = self.duration / self.step
        if abs(steps - round(steps)) > 1e-6:
            raise ValueError(f"duration {self.duration} is not a whole number of steps of {self.step}")
        return self


class PlantSection(Strict):
    params: dict[str, float] = Field(default_factory=dict, description="FMU parameters by name")
    inputs: dict[str, float] = Field(default_factory=dict, description="start values of the inputs the DUT commands "
                                     "(the mapping's actuator inputs), set before initialisation: where the plant "
                                     "starts; the DUT's commands take over at the first step")
    fmi: Literal[2, 3] = Field(3, description="FMI version of the plant FMU")


class OperatorSection(BaseModel):
    """The operator's goal. Its parameters are the other keys: each fills the goal message's DBC signals whose
    GoalParameter attribute names it (a vector fills them in signal order); the loader checks them against the
    robot's bus contract."""

    model_config = ConfigDict(extra="allow", **PLAN_MODEL)

    goal: str = Field("hold", pattern=r"^[a-z][a-z0-9_]*$", description="a goal of the robot's bus contract "
                                                                       "(its DBC's GoalName attributes)")
    enable: bool = Field(True, description="send the enable goal at the start")
    at: float = Field(0.0, ge=0.0, description="when the goal is sent [s]")
    setpoints: list[list[float]] | None = Field(
        None, description="a streamed goal (trajectory): [[t, value, ...], ...], values in the goal message's "
                          "parameter order, linear between points")
    tap: dict[str, GoalValue] | None = Field(None, description="also send the tap goal with these parameters "
                                                               "(tap mode beside a motion goal)")

    @model_validator(mode="after")
    def _parameter_types(self) -> "OperatorSection":
        for key, value in (self.model_extra or {}).items():
            _goal_value(key, value)
        for key, value in (self.tap or {}).items():
            _goal_value(f"tap.{key}", value)
        if self.setpoints is not None:
            if not self.setpoints or any(len(row) < 2 for row in self.setpoints):
                raise ValueError("setpoints must be [[t, value, ...], ...] with at least one value per row")
            times = [row[0] for row in self.setpoints]
            if any(b <= a for a, b in zip(times, times[1:])):
                raise ValueError("setpoint times must increase")
            if times[0] < 0:
                raise ValueError("setpoint times must not be negative")
        return self

    @property
    def parameters(self) -> dict[str, GoalValue]:
        return dict(self.model_extra or {})


def _goal_value(key: str, value: object) -> None:
    numbers = value if isinstance(value, list) else [value]
    if isinstance(value, str):
        return
    if not numbers or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in numbers):
        raise ValueError(f"goal parameter {key} must be a number, a list of numbers or a value name, not {value!r}")
    if any(not math.isfinite(v) for v in numbers):
        raise ValueError(f"goal parameter {key} must be finite, not {value!r}")


class PulseImpact(Strict):
    """A scripted force pulse on the tip, integrated inside the FMU at every RK4 substep."""

    kind: Literal["pulse"] = "pulse"
    t: float = Field(ge=0.0, description="onset [s]")
    duration: float = Field(gt=0.0, le=1.0, description="[s]")
    peak_force: float = Field(gt=0.0, description="[N]")
    direction: Vector3 = Field(description="unit vector, base frame")
    profile: Literal["half-sine", "rect"] = "half-sine"
    where: str | None = Field(None, description="contact site the pulse acts on (the robot description's names; "
                                                "default: its impact_site, else its first site)")

    @field_validator("direction")
    @classmethod
    def _unit(cls, value: list[float]) -> list[float]:
        return unit_vector(value, "direction")


def _impact_kind(value: Any) -> str:
    """Impacts are pulses unless they say otherwise (`kind` may be left out of a pulse)."""
    kind = value.get("kind", "pulse") if isinstance(value, dict) else getattr(value, "kind", "pulse")
    return kind if kind in ("pulse", "plate") else "unknown"


Impact = Annotated[Union[Annotated[PulseImpact, Tag("pulse")], Annotated[PlateImpact, Tag("plate")]],
                   Discriminator(_impact_kind, custom_error_type="impact_kind",
                                 custom_error_message="kind must be 'pulse' (the default) or 'plate'")]


def _obstacle_kind(value: Any) -> str:
    kind = value.get("kind") if isinstance(value, dict) else getattr(value, "kind", None)
    return kind if isinstance(kind, str) and kind in OBSTACLE_KINDS else "unknown"


#: The obstacle union, built from the registry: each kind owns its schema (harness/obstacles/<kind>.py).
Obstacle = Annotated[Union[tuple(Annotated[cls.Spec, Tag(kind)] for kind, cls in OBSTACLE_KINDS.items())],
                     Discriminator(_obstacle_kind, custom_error_type="obstacle_kind",
                                   custom_error_message=f"kind must be one of {', '.join(OBSTACLE_KINDS)}")]


class Fault(BaseModel):
    """A sensor fault (signal = "<FMU variable>") or a bus fault (message = "<DBC message>" | node = "<node>");
    kind-specific parameters sit beside these keys."""

    model_config = ConfigDict(extra="allow", **PLAN_MODEL)

    kind: str
    signal: str | None = None
    message: str | None = None
    node: str | None = None
    start: float = Field(0.0, ge=0.0)
    end: float | None = Field(None, gt=0.0)
    name: str | None = None

    @model_validator(mode="after")
    def _one_target(self) -> "Fault":
        targets = [k for k in ("signal", "message", "node") if getattr(self, k) is not None]
        if len(targets) != 1:
            raise ValueError("give exactly one of signal (a sensor fault), message or node (a bus fault)")
        if self.end is not None and self.end <= self.start:
            raise ValueError(f"end {self.end} must come after start {self.start}")
        return self   # the parameters: the kind's own class checks them (the loader asks it)

    @property
    def given(self) -> dict[str, Any]:
        """The kind-specific parameters as the plan gives them (checked by the kind: harness/parameters.py)."""
        return dict(self.model_extra or {})

    @property
    def parameters(self) -> dict[str, float]:
        return {key: float(value) for key, value in (self.model_extra or {}).items()}


_IDENTIFIER = r"[A-Za-z_][A-Za-z0-9_]*"
_MODULE, _CLASS = re.compile(rf"{_IDENTIFIER}(\.{_IDENTIFIER})*"), re.compile(_IDENTIFIER)


class DutSection(Strict):
    node: str = Field("none", description='"module:Class" (a class with the node interface), "external" or "none"')
    preset: str | None = None
    config: dict[str, Any] = Field(default_factory=dict, description="the node's own settings (finite numbers)")

    @field_validator("node")
    @classmethod
    def _form(cls, value: str) -> str:
        if value in ("external", "none"):
            return value
        module, colon, name = value.partition(":")
        if not colon:
            raise ValueError(f'{value!r} is not "module:Class", "external" or "none"')
        if not _MODULE.fullmatch(module):
            raise ValueError(f'{value!r}: {module!r} is not a module path (give "module:Class")' if module else
                             f'{value!r} names no module (give "module:Class")')
        if not _CLASS.fullmatch(name):
            raise ValueError(f'{value!r}: {name!r} is not a class name (give "module:Class")' if name else
                             f'{value!r} names no class (give "module:Class")')
        return value

    @field_validator("config")
    @classmethod
    def _finite(cls, value: dict[str, Any]) -> dict[str, Any]:
        where = non_finite(value)
        if where is not None:
            raise ValueError(f"{where} is not a finite number (NaN and infinities are refused)")
        return value


class EStop(Strict):
    at: float = Field(ge=0.0, description="when the operator presses the e-stop [s]")
    release: float | None = Field(None, description="when it is released [s] (none: held to the end of the run)")

    @model_validator(mode="after")
    def _released_after(self) -> "EStop":
        if self.release is not None and not self.release > self.at:
            raise ValueError(f"release {self.release} must come after at {self.at}")
        return self


class SafetySection(Strict):
    """What the rig's safety functions do in this plan (the limits themselves belong to the robot description)."""

    on_watchdog: Literal["end", "continue"] = Field(
        "end", description="when the heartbeat watchdog trips: end the run there, or go on with the plant in its "
                           "safe state until the DUT's heartbeats return")
    estop: list[EStop] = Field(default_factory=list, description="the operator's e-stops: [{at, release}, ...]")

    @model_validator(mode="after")
    def _one_at_a_time(self) -> "SafetySection":
        for i, (first, second) in enumerate(zip(self.estop, self.estop[1:])):
            if first.release is None or second.at < first.release:
                raise ValueError(f"estop[{i + 1}] (at {second.at}) starts before estop[{i}] is released")
        return self


class InstrumentEntry(Strict):
    """An instrument read beside the bus (harness.instruments.channel): its readings land in the traces as
    `instrument.<name>` with their own timestamps."""

    kind: str = Field(description="an instrument kind (harness.instruments.channel.INSTRUMENT_KINDS): force_gauge")
    name: str = Field("gauge", pattern=r"^[a-z][a-z0-9_]*$", description="its trace column: instrument.<name>")
    port: str = Field("emulated", min_length=1,
                      description='"emulated" (the rig\'s own gauge on a pseudo-terminal, reading the plant\'s '
                                  'truth force) or a serial port / pyserial URL of a real one, e.g. /dev/ttyUSB0')
    rate: float = Field(1000.0, gt=0.0, le=1000.0, description="readings per second [Hz]")
    site: str | None = Field(None, description="emulated: the contact site whose force it reads (default: the "
                                               "robot's impact site)")
    baudrate: int = Field(115200, gt=0)
    resolution: float = Field(0.001, gt=0.0, description="emulated: the display's resolution [N]")
    noise: float = Field(0.002, ge=0.0, description="emulated: the reading's noise, standard deviation [N]")
    lag: float = Field(0.005, ge=0.0, description="emulated: the load cell's first-order time constant [s]")
    range: float = Field(50.0, gt=0.0, description="emulated: full scale [N], readings saturate there")


class GoldenSection(Strict):
    trace: str = Field(description="golden file, e.g. fixtures/golden/<plan>.parquet")
    signals: list[str] = Field(min_length=1)
    tolerance: dict[str, Annotated[float, Field(ge=0.0)]] = Field(default_factory=dict,
                                                                  description="absolute tolerance per signal")
    default_tolerance: float = Field(1e-9, ge=0.0)
    decimate: int = Field(10, ge=1, description="keep every n-th sample in the golden file")


class Expectation(Strict):
    metric: str
    op: Literal[OPS]  # type: ignore[valid-type]
    value: float
    id: str | None = None


class Plan(Strict):
    """A whole test plan (one TOML file)."""

    plan: PlanSection
    plant: PlantSection = Field(default_factory=PlantSection)
    operator: OperatorSection = Field(default_factory=lambda: OperatorSection(goal="enable"))
    impact: list[Impact] = Field(default_factory=list)
    obstacle: list[Obstacle] = Field(default_factory=list)
    fault: list[Fault] = Field(default_factory=list)
    dut: DutSection = Field(default_factory=DutSection)
    safety: SafetySection = Field(default_factory=SafetySection)
    instrument: list[InstrumentEntry] = Field(default_factory=list)
    golden: GoldenSection | None = None
    expect: list[Expectation] = Field(default_factory=list)


def json_schema() -> dict[str, Any]:
    schema = Plan.model_json_schema()
    schema["title"] = "contact-robot HIL rig test plan"
    return schema
