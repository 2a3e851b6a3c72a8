"""A sweep's results on disk, written as each cell finishes, every file atomically.

``DIR/cells/<cell-id>.json``: a finished cell: its parameters (:meth:`~fingerprint_slam.
sweep.cells.Cell.params`), ``status: "done"``, ``metrics``, ``wall_s`` (the seconds of the
attempt that finished) and ``attempts``.  ``DIR/cells/<cell-id>.failed.json``: a cell
that failed both attempts, with ``error`` (one line) and ``details`` (traceback and the
tail of its output); a failed cell is not finished, so a rerun runs it again (and removes
the failure file when it succeeds).  ``DIR/cells.csv``: one row per cell of the grid that
has a result (done or failed), rewritten after each: the columns ``id, point, job, input,
seed, status, attempts, wall_s, error``, one ``override.<key>`` column per override key,
then the metrics (a metric named like one of those columns is written ``metric.<name>``).
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from fingerprint_slam.io.atomic import atomic_write_text
from fingerprint_slam.sweep.cells import Cell

__all__ = ["PARAMETER_COLUMNS", "CellStore", "record_row"]

#: the first columns of cells.csv
PARAMETER_COLUMNS = ("id", "point", "job", "input", "seed", "status", "attempts", "wall_s",
                     "error")


def _json(payload: Mapping[str, Any]) -> str:
    # no NaN in the files: numbers that are not finite are None already (jobs.numeric_leaves)
    return json.dumps(payload, indent=2, allow_nan=False) + "\n"


def record_row(record: Mapping[str, Any]) -> dict[str, Any]:
    """A result record as one flat row of cells.csv (module docstring)."""
    row = {name: record.get(name) for name in PARAMETER_COLUMNS}
    for key, value in (record.get("overrides") or {}).items():
        row[f"override.{key}"] = json.dumps(value) if isinstance(value, list | dict) else value
    for name, value in (record.get("metrics") or {}).items():
        row[f"metric.{name}" if name in row else name] = value
    return row


class CellStore:
    """The result files of one sweep folder (module docstring)."""

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)
        self.folder = self.out / "cells"

    def done_path(self, cell: Cell) -> Path:
        """The file of a finished cell."""
        return self.folder / f"{cell.id}.json"

    def failed_path(self, cell: Cell) -> Path:
        """The file of a failed cell."""
        return self.folder / f"{cell.id}.failed.json"

    def finished(self, cell: Cell) -> dict[str, Any] | None:
        """The record of ``cell`` when an earlier run finished it, else None (also for a
        file that cannot be read: the cell runs again and replaces it)."""
        try:
            record = json.loads(self.done_path(cell).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if not isinstance(record, dict) or record.get("id") != cell.id \
                or record.get("status") != "done":
            return None
        return record

    def write_done(self, cell: Cell, metrics: Mapping[str, Any], wall_s: float,
                   attempts: int) -> dict[str, Any]:
        """Store a finished cell; returns its record."""
        record = {**cell.params(), "status": "done", "attempts": attempts,
                  "wall_s": round(float(wall_s), 4), "metrics": dict(metrics)}
        self.folder.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.done_path(cell), _json(record))
        with contextlib.suppress(FileNotFoundError):
            self.failed_path(cell).unlink()  # an earlier run's failure, now superseded
        return record

    def write_failed(self, cell: Cell, error: str, details: str,
                     attempts: int) -> dict[str, Any]:
        """Store a failed cell; returns its record (without the details)."""
        record = {**cell.params(), "status": "failed", "attempts": attempts, "error": error}
        self.folder.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.failed_path(cell), _json({**record, "details": details}))
        return record

    def write_table(self, records: Sequence[Mapping[str, Any]]) -> Path:
        """Rewrite ``DIR/cells.csv`` from ``records``; returns its path."""
        import pandas as pd

        rows = [record_row(record) for record in records]
        table = pd.DataFrame(rows, columns=_columns(rows))
        path = self.out / "cells.csv"
        atomic_write_text(path, table.to_csv(index=False))
        return path


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The columns of ``rows`` in order: parameters, overrides, metrics (first seen)."""
    seen: dict[str, None] = dict.fromkeys(PARAMETER_COLUMNS)
    overrides = {k: None for row in rows for k in row if k.startswith("override.")}
    seen.update(overrides)
    seen.update({k: None for row in rows for k in row})
    return list(seen)
