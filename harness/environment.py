"""The environment script: turns a plan's impacts and obstacles into plant inputs each step — the force pulse due
at each site, and the pose and velocity of every half-space and sphere slot (docs/fmu-interface.md). Obstacle
kinds are registered classes (harness/obstacles); each owns some of the plant's slots."""
from __future__ import annotations

from typing import Sequence

from harness.obstacles import OBSTACLE_KINDS, ObstacleModel, Reaction, SlotNeeds
from harness.obstacles.plate import Plate, PlateImpact
from harness.plan.schema import Plan, PulseImpact
from harness.plant_interface import HALF_SPACE_INPUTS, PULSE_INPUTS, SPHERE_INPUTS, PlantInterface
from harness.robot import Robot

_PULSE_FIELDS, _HALF_SPACE_FIELDS, _SPHERE_FIELDS = len(PULSE_INPUTS), len(HALF_SPACE_INPUTS), len(SPHERE_INPUTS)


def obstacle_models(plan: Plan) -> list[ObstacleModel]:
    """One model per plan obstacle, then one per plate impact, in plan order."""
    step = plan.plan.step
    models = [OBSTACLE_KINDS[o.kind](o, step) for o in plan.obstacle]
    return models + [Plate(i, step) for i in plan.impact if isinstance(i, PlateImpact)]


def slots_needed(plan: Plan) -> SlotNeeds:
    total = SlotNeeds()
    for model in obstacle_models(plan):
        total = total + type(model).needs(model.spec)
    return total


def assign_slots(models: Sequence[ObstacleModel]) -> tuple[list[ObstacleModel], list[ObstacleModel]]:
    """Give each model its first half-space and sphere slot, in plan order; returns the model owning each used
    half-space slot and each used sphere slot (slot k at index k - 1), so a slot's truth leads back to its object."""
    half_spaces: list[ObstacleModel] = []
    spheres: list[ObstacleModel] = []
    for model in models:
        needs = type(model).needs(model.spec)
        model.first_half_space, model.first_sphere = len(half_spaces), len(spheres)
        half_spaces += [model] * needs.half_spaces
        spheres += [model] * needs.spheres
    return half_spaces, spheres


def pulse_site(pulse: PulseImpact, robot: Robot) -> int:
    """The 1-based site a pulse acts on (its `where`, default the robot's `impact_site` or first site)."""
    return robot.site_index(pulse.where if pulse.where is not None else robot.default_site)


class Environment:
    """Writes the plant inputs for the step starting at t: each site's pulse that is due and every slot."""

    def __init__(self, plan: Plan, robot: Robot, interface: PlantInterface, include_contacts: bool = True):
        self.interface = interface
        self.models = obstacle_models(plan) if include_contacts else []
        pulses = [i for i in plan.impact if isinstance(i, PulseImpact)] if include_contacts else []
        self.pulses: list[list[PulseImpact]] = [
            sorted((p for p in pulses if pulse_site(p, robot) == j), key=lambda p: p.t)
            for j in range(1, interface.pulses.count + 1)]
        self._next_pulse = [0] * len(self.pulses)
        self.input_names = interface.pulses.inputs() + interface.half_spaces.inputs() + interface.spheres.inputs()
        self.reaction_names = interface.reaction_outputs()
        self.reaction = Reaction([(0.0, 0.0, 0.0)] * interface.sites, [0.0] * interface.half_spaces.count,
                                 [0.0] * interface.spheres.count)
        self._half_space_base = interface.pulses.count * _PULSE_FIELDS
        self._sphere_base = self._half_space_base + interface.half_spaces.count * _HALF_SPACE_FIELDS
        assign_slots(self.models)

    def observe(self, values: Sequence[float]) -> None:
        """The plant's truth after a step, in `reaction_names` order."""
        sites = self.interface.sites
        reaction = self.reaction
        reaction.site_refs = [tuple(values[3 * j:3 * j + 3]) for j in range(sites)]
        n_half = len(reaction.half_space_forces)
        reaction.half_space_forces = list(values[3 * sites:3 * sites + n_half])
        reaction.sphere_forces = list(values[3 * sites + n_half:])

    def write_inputs(self, t_s: float, inputs: list | Sequence[float]) -> None:
        """Fill `inputs` (in `input_names` order) for the step starting at t."""
        for site in range(len(self.pulses)):
            self._write_pulse(site, t_s, inputs)
        for model in self.models:
            for j, (normal, offset, velocity) in enumerate(model.half_spaces(t_s, self.reaction)):
                at = self._half_space_base + (model.first_half_space + j) * _HALF_SPACE_FIELDS
                inputs[at:at + _HALF_SPACE_FIELDS] = [*normal, offset, *velocity, *model.surface]
            for j, (centre, radius, velocity) in enumerate(model.spheres(t_s, self.reaction)):
                at = self._sphere_base + (model.first_sphere + j) * _SPHERE_FIELDS
                inputs[at:at + _SPHERE_FIELDS] = [*centre, radius, *velocity, *model.surface]

    def _write_pulse(self, site: int, t_s: float, inputs) -> None:
        pulses, at = self.pulses[site], site * _PULSE_FIELDS
        n = self._next_pulse[site]
        while n < len(pulses) and pulses[n].t + pulses[n].duration <= t_s:
            n += 1
        self._next_pulse[site] = n
        if n >= len(pulses):
            inputs[at + 1] = 0.0  # no pulse left: zero duration
            return
        pulse = pulses[n]
        inputs[at:at + _PULSE_FIELDS] = [pulse.t, pulse.duration, pulse.peak_force, *pulse.direction,
                                         0.0 if pulse.profile == "half-sine" else 1.0]
