"""The rig-facing FMU interface (docs/fmu-interface.md) as found in one FMU's model description: its contact sites,
pulse sites, half-space and sphere slots. Counts come from the variable names, never from a second copy."""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Mapping

XYZ = ("x", "y", "z")
SITE_OUTPUTS = ("contact", *(f"{q}_{a}" for q in ("ref", "force", "point", "impulse") for a in XYZ))
UNOBSERVABLE = tuple(f"unobservable_{a}" for a in XYZ)
PULSE_INPUTS = ("onset", "duration", "peak", "dir_x", "dir_y", "dir_z", "shape")
HALF_SPACE_INPUTS = ("nx", "ny", "nz", "d", "vx", "vy", "vz", "stiffness", "damping", "stiffening")
SPHERE_INPUTS = ("cx", "cy", "cz", "radius", "vx", "vy", "vz", "stiffness", "damping", "stiffening")


class InterfaceError(ValueError):
    """An FMU that does not expose the rig-facing interface completely; names the FMU and the missing variable."""


@dataclass(frozen=True)
class SlotGroup:
    """A family of numbered slots (`<prefix>_<k>_<field>`, k = 1..count) with their input fields and one output."""

    prefix: str
    count: int
    fields: tuple[str, ...]
    output: str | None                    # e.g. "force": `<prefix>_<k>_force`

    def inputs(self) -> list[str]:
        return [f"{self.prefix}_{k}_{f}" for k in range(1, self.count + 1) for f in self.fields]

    def outputs(self) -> list[str]:
        return [f"{self.prefix}_{k}_{self.output}" for k in range(1, self.count + 1)] if self.output else []


@dataclass(frozen=True)
class PlantInterface:
    sites: int
    unobservable: tuple[bool, ...]        # per site: does it export site_<j>_unobservable_*?
    pulses: SlotGroup                     # pulse_<j>_*: pulse j acts at site j
    half_spaces: SlotGroup
    spheres: SlotGroup

    def site_vector(self, site: int, quantity: str) -> list[str]:
        return [f"site_{site}_{quantity}_{a}" for a in XYZ]

    def reaction_outputs(self) -> list[str]:
        """What the environment reads back after each step: every site's reference point, every slot's force."""
        refs = [name for j in range(1, self.sites + 1) for name in self.site_vector(j, "ref")]
        return refs + self.half_spaces.outputs() + self.spheres.outputs()


def _count(names: set[str], prefix: str, marker: str) -> int:
    pattern = re.compile(rf"^{prefix}_(\d+)_{marker}$")
    indices = sorted(int(m[1]) for n in names if (m := pattern.match(n)))
    if indices != list(range(1, len(indices) + 1)):
        raise InterfaceError(f"{prefix} slots are not numbered 1..N without gaps: {indices}")
    return len(indices)


def _require(variables: Mapping, names: list[str], causality: str, fmu: str) -> None:
    for name in names:
        spec = variables.get(name)
        if spec is None:
            raise InterfaceError(f"{fmu}: the FMU lacks {name} (docs/fmu-interface.md)")
        if spec.causality != causality:
            raise InterfaceError(f"{fmu}: {name} is an {spec.causality}, the interface needs an {causality}")


def read_interface(variables: Mapping, fmu: str) -> PlantInterface:
    """The interface of an FMU from its variables (name -> VariableSpec with .causality); InterfaceError if a
    group is incomplete."""
    names = set(variables)
    sites = _count(names, "site", "contact")
    if sites == 0:
        raise InterfaceError(f"{fmu}: the FMU has no contact site (site_1_contact, docs/fmu-interface.md)")
    _require(variables, [f"site_{j}_{o}" for j in range(1, sites + 1) for o in SITE_OUTPUTS], "output", fmu)
    unobservable = tuple(f"site_{j}_unobservable_x" in names for j in range(1, sites + 1))
    for j, has in enumerate(unobservable, start=1):
        if has:
            _require(variables, [f"site_{j}_{o}" for o in UNOBSERVABLE], "output", fmu)
    pulses = SlotGroup("pulse", _count(names, "pulse", "onset"), PULSE_INPUTS, None)
    if pulses.count > sites:
        raise InterfaceError(f"{fmu}: {pulses.count} pulse sites but only {sites} contact sites")
    half_spaces = SlotGroup("obstacle", _count(names, "obstacle", "nx"), HALF_SPACE_INPUTS, "force")
    spheres = SlotGroup("sphere", _count(names, "sphere", "cx"), SPHERE_INPUTS, "force")
    for group in (pulses, half_spaces, spheres):
        _require(variables, group.inputs(), "input", fmu)
        _require(variables, group.outputs(), "output", fmu)
    return PlantInterface(sites, unobservable, pulses, half_spaces, spheres)
