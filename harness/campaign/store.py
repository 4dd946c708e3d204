"""The campaign's result store: one parquet file, `runs.parquet` in the store's folder, one row per run keyed by the
run's hash (harness.campaign.resolve.run_key). It is rewritten whole after each run, to a temporary file first and
then renamed over the old one, so a kill at any moment leaves the last complete file; pandas reads it directly."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from harness.interrupts import INTERRUPTS

FILE_NAME = "runs.parquet"


class ResultStore:
    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.path = self.folder / FILE_NAME
        self.rows: list[dict[str, Any]] = []
        if self.path.exists():
            try:
                self.rows = pq.read_table(self.path).to_pylist()
            except (OSError, pa.ArrowException) as error:
                raise ValueError(f"{self.path}: not a readable result store ({error})") from None
        self.keys = {row["key"] for row in self.rows}

    def add(self, row: dict[str, Any]) -> None:
        """Store one run's row (a key already stored is replaced) and write the file."""
        if row["key"] in self.keys:
            self.rows = [old for old in self.rows if old["key"] != row["key"]]
        self.rows.append(row)
        self.keys.add(row["key"])
        self.write()

    def write(self) -> None:
        columns: dict[str, None] = {}
        for row in self.rows:
            columns.update(dict.fromkeys(row))
        table = pa.Table.from_pylist([{name: row.get(name) for name in columns} for row in self.rows])
        self.folder.mkdir(parents=True, exist_ok=True)
        partial = self.path.with_name(f".{FILE_NAME}.{os.getpid()}.partial")
        with INTERRUPTS.held():             # a signal waits for the rename: the old file or the new, never half
            pq.write_table(table, partial)
            os.replace(partial, self.path)
