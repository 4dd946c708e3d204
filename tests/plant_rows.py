"""The physics tests' way to run a plant FMU directly: its outputs after initialisation and after each step."""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from harness.plant import Plant


def plant_rows(path, params: Mapping[str, float] | None, inputs: Mapping[str, float] | None, steps: int,
               names: Sequence[str], schedule: Callable[[int], Mapping[str, float]] | None = None,
               step: float = 1e-3) -> np.ndarray:
    """Outputs `names` after initialisation (row 0) and after each step of `step` s; schedule(n) gives inputs set
    before step n."""
    with Plant(path) as plant:
        plant.set_parameters(dict(params or {}))
        plant.set_inputs(dict(inputs or {}))
        plant.initialize(0.0)
        rows = [[plant.get(name) for name in names]]
        for n in range(steps):
            if schedule:
                plant.set_inputs(schedule(n))
            plant.do_step(n * step, step)
            rows.append([plant.get(name) for name in names])
    return np.array(rows)
