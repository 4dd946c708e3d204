"""Signal traces of one run — plant truth, measured values and DUT diagnostics, one row per step — in
preallocated arrays, written as Parquet (a columnar format pandas and pyarrow read)."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from buscontract.codec import codecs_for
from buscontract.contract import ContractError

DIAG_MESSAGE = "DetectorOutputs"     # the contract's per-sample diagnostics message on the diag channel


def diag_message_signals(contract: str) -> list[str]:
    """The signals of the contract's diagnostics message (none without a diag DBC or that message)."""
    try:
        codecs = codecs_for(contract, diag=True)
    except ContractError:
        return []
    return list(codecs[DIAG_MESSAGE].signal_names) if DIAG_MESSAGE in codecs else []


def trace_columns(variables: Mapping, channels: Sequence[str], contract: str) -> list[str]:
    outputs = [name for name, spec in variables.items() if spec.causality == "output"]
    return (["time"] + [f"truth.{n}" for n in outputs] + [f"measured.{c}" for c in channels]
            + [f"diag.{s}" for s in diag_message_signals(contract)])


class TraceRecorder:
    """Rows 0..n_rows-1 (row n: time t_n; truth at t_n, measured at t_n, the DUT's diagnostics of step n)."""

    def __init__(self, n_rows: int, truth: Sequence[str], measured: Sequence[str], diag: Sequence[str]):
        self.truth_names, self.measured_names, self.diag_names = list(truth), list(measured), list(diag)
        self.time = np.zeros(n_rows)
        self.truth = np.full((n_rows, len(truth)), np.nan)
        self.measured = np.full((n_rows, len(measured)), np.nan)
        self.diag = np.full((n_rows, len(diag)), np.nan)
        self.rows = 0

    def record(self, row: int, t_s: float, truth, measured: Sequence[float] | None = None,
               diag: Sequence[float] | None = None) -> None:
        self.time[row] = t_s
        self.truth[row] = np.frombuffer(truth, dtype=np.float64) if not isinstance(truth, np.ndarray) else truth
        if measured is not None:
            self.measured[row] = measured
        if diag is not None:
            self.diag[row] = diag
        self.rows = max(self.rows, row + 1)

    def note_rows(self, rows: int) -> None:
        """Rows another writer filled in these arrays (the compiled plant side writes its rows in place)."""
        self.rows = max(self.rows, rows)

    def columns(self) -> dict[str, np.ndarray]:
        n = self.rows
        out = {"time": self.time[:n]}
        out.update({f"truth.{name}": self.truth[:n, i] for i, name in enumerate(self.truth_names)})
        out.update({f"measured.{name}": self.measured[:n, i] for i, name in enumerate(self.measured_names)})
        out.update({f"diag.{name}": self.diag[:n, i] for i, name in enumerate(self.diag_names)})
        return out


def write_table(columns: Mapping[str, np.ndarray], path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table = pa.table({name: pa.array(values) for name, values in columns.items()})
    pq.write_table(table, str(path), compression="zstd")


def read_table(path: str | Path, columns: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    table = pq.read_table(str(path), columns=list(columns) if columns else None)
    return {name: table.column(name).to_numpy() for name in table.column_names}
