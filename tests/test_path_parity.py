"""Every landed plan run both ways — the lockstep bus compiled (harness/kernel/bus.c) and its Python reference
(harness/bus/network.py, `RunOptions.reference_bus`) — gives the same can.blf bytes, the same traces and the same
result.json outside `timing`; and each run's `timing.path` says which bus it ran."""
from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from harness.cli import main

PLANS = sorted((Path(__file__).resolve().parents[1] / "test_plans" / "tendril").glob("*.toml"))


def _outputs(plan: Path, folder: Path, reference_bus: bool) -> tuple[bytes, dict, dict]:
    arguments = ["run", str(plan), "--out", str(folder), "--no-progress"] + (["--reference-bus"] if reference_bus else [])
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(arguments) in (0, 1)
    (run_dir,) = [p for p in folder.iterdir() if p.is_dir()]
    record = json.loads((run_dir / "result.json").read_text().replace(str(folder), "<out>"))
    path = record.pop("timing")["path"]
    assert path["lockstep_bus"] == ("python: the run asked for the Python reference" if reference_bus else
                                    "compiled"), path
    table = pq.read_table(run_dir / "traces.parquet").to_pydict()
    return (run_dir / "can.blf").read_bytes(), table, record


@pytest.mark.parametrize("plan", PLANS, ids=[p.stem for p in PLANS])
def test_both_paths_give_the_same_run(plan, tmp_path):
    compiled = _outputs(plan, tmp_path / "compiled", reference_bus=False)
    reference = _outputs(plan, tmp_path / "reference", reference_bus=True)
    assert compiled[0] == reference[0], "can.blf differs"
    assert compiled[1].keys() == reference[1].keys()
    for name in compiled[1]:
        np.testing.assert_array_equal(np.asarray(compiled[1][name], dtype=float),
                                      np.asarray(reference[1][name], dtype=float), err_msg=name)
    assert compiled[2] == reference[2]
