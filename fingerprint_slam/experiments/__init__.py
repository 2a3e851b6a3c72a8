"""Reproductions of the thesis's result tables, one module per table.

``run_experiment(name, seed=…, out=…)`` runs one and writes ``NAME.md``, ``NAME.csv`` and
``NAME.json`` under ``out``.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from fingerprint_slam.experiments.report import ResultTable, write_result

__all__ = ["EXPERIMENTS", "ResultTable", "run_experiment", "write_result"]

#: experiment name → "module:function" under fingerprint_slam.experiments
EXPERIMENTS = {
    "table4.1": "table4_1:run",
    "table4.7": "table4_7:run",
    "table5.1": "table5:run_5_1",
    "table5.2": "table5:run_5_2",
    "table5.3": "table5:run_5_3",
}


def run_experiment(name: str, seed: int = 0, out: str | Path = "results", quick: bool = False):
    """Run experiment ``name`` and write its tables under ``out``; returns the file paths."""
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; choose one of: {', '.join(EXPERIMENTS)}")
    module_name, function = EXPERIMENTS[name].split(":")
    module = importlib.import_module(f"fingerprint_slam.experiments.{module_name}")
    table: ResultTable = getattr(module, function)(seed=seed, quick=quick)
    print(table.protocol)
    return write_result(table, out)
