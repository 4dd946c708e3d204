"""The campaign's result store: one parquet file, `runs.parquet` in the store's folder, one row per run keyed by the
run's hash (harness.campaign.resolve.run_key). It is rewritten whole after each batch of finished runs, to a
temporary file first and then renamed over the old one, so a kill at any moment leaves the last complete file;
pandas reads it directly. Writers hold a lock on the file and merge what another writer stored meanwhile. A
campaign's threshold sweeps are a second store of the same kind beside it, `sweeps.parquet`."""
from __future__ import annotations

import fcntl
import os
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from harness.interrupts import INTERRUPTS

FILE_NAME = "runs.parquet"
SWEEP_FILE = "sweeps.parquet"     # a campaign's threshold sweeps, a store of the same kind


class ResultStore:
    def __init__(self, folder: str | Path, file_name: str = FILE_NAME):
        self.folder = Path(folder)
        self.path = self.folder / file_name
        if self.folder.exists() and not self.folder.is_dir():
            raise ValueError(f"{self.folder}: the result store must be a folder")
        self.rows: list[dict[str, Any]] = self._read()
        self.keys = {row["key"] for row in self.rows}

    def _read(self) -> list[dict[str, Any]]:
        if not self.path.exists():
            return []
        try:
            rows = pq.read_table(self.path).to_pylist()
        except (OSError, pa.ArrowException) as error:
            raise ValueError(f"{self.path}: not a readable result store ({error})") from None
        if rows and "key" not in rows[0]:
            raise ValueError(f"{self.path}: not a result store (no key column)")
        return rows

    def add(self, row: dict[str, Any], write: bool = True) -> None:
        """Store one run's row (a key already stored is replaced); `write=False` leaves the file for `write()`."""
        if row["key"] in self.keys:
            self.rows = [old for old in self.rows if old["key"] != row["key"]]
        self.rows.append(row)
        self.keys.add(row["key"])
        if write:
            self.write()

    def write(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        with open(self.folder / f".{self.path.stem}.lock", "w") as lock, INTERRUPTS.held():
            fcntl.flock(lock, fcntl.LOCK_EX)        # another campaign on this store: merge, never overwrite
            mine = {row["key"] for row in self.rows}
            self.rows = [row for row in self._read() if row["key"] not in mine] + self.rows
            self.keys = {row["key"] for row in self.rows}
            write_atomically(_table(self.rows), self.path)


def write_atomically(table: pa.Table, path: Path) -> None:
    """The table to a partial file beside `path`, then renamed over it: a kill leaves the old file or the new."""
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    with INTERRUPTS.held():
        pq.write_table(table, partial)
        os.replace(partial, path)


def write_text_atomically(text: str, path: Path) -> None:
    """A text file (the campaign's report) written as the store is: a partial file renamed into place."""
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    with INTERRUPTS.held():
        partial.write_text(text, encoding="utf-8")
        os.replace(partial, path)


def _table(rows: list[dict[str, Any]]) -> pa.Table:
    """The rows as one table: every column any row has; a column whose values are of more than one kind (a
    number in one row, a string in another: a refused point's) is stored as text."""
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    data = {name: [row.get(name) for row in rows] for name in columns}
    for name, values in data.items():
        kinds = {_kind(value) for value in values if value is not None}
        if len(kinds) > 1:
            data[name] = [None if value is None else str(value) for value in values]
    return pa.Table.from_pydict(data)


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    return type(value).__name__
