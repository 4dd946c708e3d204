"""The continuum robots the production node controls, found by name (`config.robot`): the messages of each robot's
bus contract it reads and writes, its estimator, and the actuation turning a pose setpoint into commands. One
ContinuumNode serves them all; a robot is a row here plus its preset file, contact/presets/<robot>.toml."""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from contact.controller import InverseStatics, SectionModel
from contact.detectors import tip_weight
from contact.estimation import Estimator
from contact.kinematics import jacobian, jacobian_transpose_times
from contact.muscles import MuscleEstimator, MuscleStatics
from contact.presets import Preset


class TendonActuation:
    """Motor reel-ins (position) or tensions (tension) holding a bend, by the Tendril's inverse statics."""

    def __init__(self, preset: Preset, config: Mapping[str, Any]):
        model = preset.model
        self.mode = config["actuation"]
        weight = tip_weight(model)

        def gravity_moment(theta_x: float, theta_y: float) -> tuple[float, float]:
            """J_θᵀ m g⃗ at θ [N m] (the DUT's own model)."""
            return jacobian_transpose_times(jacobian(model.s, theta_x, theta_y), *weight)

        self.statics = InverseStatics(SectionModel(model.s, model.R, model.EI, float(config["k_t"]), model.T0,
                                                   model.m_tip, tuple(model.g)), gravity_moment)

    def command(self, bends: Sequence[float], lengths: Sequence[float] | None) -> Sequence[float]:
        theta = (bends[0], bends[1])
        return self.statics.motor_positions(theta) if self.mode == "position" else self.statics.tensions(theta)

    def nominal_lengths(self, bends: Sequence[float]) -> None:
        """An inextensible section has no length to choose."""
        return None


class PressureActuation:
    """Muscle-group pressures holding each section's bend and length, by the OctArm's inverse statics."""

    def __init__(self, preset: Preset, config: Mapping[str, Any]):
        self.statics = MuscleStatics(preset.model)
        self.p_max = preset.model.p_max
        self._last: tuple[tuple, list[float]] | None = None   # a held setpoint's pressures, solved once

    def command(self, bends: Sequence[float], lengths: Sequence[float] | None) -> Sequence[float]:
        """The pressures of the pose, held inside [0, p_max] (the supply: a pose needing more is out of reach)."""
        key = (tuple(bends), None if lengths is None else tuple(lengths))
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        if lengths is None:
            lengths = self.statics.nominal_lengths(bends)
        pressures = [min(max(p, 0.0), self.p_max) for p in self.statics.pressures(self.statics.pose(bends, lengths))]
        self._last = (key, pressures)
        return pressures

    def nominal_lengths(self, bends: Sequence[float]) -> list[float]:
        return self.statics.nominal_lengths(bends)


@dataclass(frozen=True)
class ContinuumRobot:
    name: str
    length_message: str                   # the length changes the estimator reads
    effort_message: str                   # the tensions or pressures it reads
    other_sensor_messages: tuple[str, ...]   # checked and counted in SensorFrameStatus, not read
    commands: Mapping[str, str]           # actuation -> command message
    config_defaults: Mapping[str, Any]    # the node's own settings for this robot ([dut] config)
    estimator: Callable[[Preset], Any]
    actuation: Callable[[Preset, Mapping[str, Any]], Any]
    mode_ids: Mapping[str, int] = field(default_factory=dict)   # actuation -> ControllerActuation

    @property
    def sensor_messages(self) -> tuple[str, ...]:
        return (self.length_message, self.effort_message, *self.other_sensor_messages)


ROBOTS: dict[str, ContinuumRobot] = {}


def register_robot(robot: ContinuumRobot) -> ContinuumRobot:
    if robot.name in ROBOTS:
        raise ValueError(f"continuum robot {robot.name!r} is already registered")
    ROBOTS[robot.name] = robot
    return robot


def find_continuum_robot(name: str) -> ContinuumRobot:
    if name not in ROBOTS:
        raise ValueError(f"ContinuumNode: config.robot = {name!r} is not a continuum robot this node knows "
                         f"(known: {', '.join(ROBOTS)})")
    return ROBOTS[name]


register_robot(ContinuumRobot(
    "tendril", "TendonLengths", "TendonTensions", ("MotorPositions",),
    {"position": "MotorCommand", "tension": "TensionCommand"}, {"k_t": 5000.0, "actuation": "position"},
    Estimator, TendonActuation, {"position": 0, "tension": 1}))
register_robot(ContinuumRobot(
    "octarm", "MuscleLengths", "MusclePressures", (), {"pressure": "PressureCommand"}, {"actuation": "pressure"},
    MuscleEstimator, PressureActuation, {"pressure": 0}))
