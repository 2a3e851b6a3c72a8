"""Sweeps on a 2-worker dask LocalCluster: the same results as in-process, and a worker
that dies costs only its cell.

The workers are spawned processes that start with this process's ``sys.path`` (the
repository root, pytest's rootdir, is on it), so they import the job functions of
``tests.fingerprint_slam.sweep.jobs`` by name.  ``run_sweep`` opens and closes its own
cluster and client (context managers), so no worker outlives a test.
"""

from __future__ import annotations

import json
import os

import pytest

from fingerprint_slam.sweep import parse_spec, run_sweep
from fingerprint_slam.sweep.pinning import worker_cores

JOBS = "tests.fingerprint_slam.sweep.jobs"

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _metrics(result) -> dict:
    return {r["id"]: (r["status"], r["attempts"], r["metrics"]) for r in result.records}


def test_two_workers_give_the_serial_results(tmp_path) -> None:
    # table5.3 --quick is the cheapest real job (a tenth of a second once imported)
    spec = parse_spec(f"""
seeds = [0, 1]
[[jobs]]
job = "experiment"
experiments = ["table5.3"]
quick = true
[[jobs]]
job = "{JOBS}:square"
worlds = ["abc"]
""")
    on_dask = run_sweep(spec, tmp_path / "dask", workers=2, progress=False)
    serial = run_sweep(spec, tmp_path / "serial", serial=True, progress=False)
    assert on_dask.ran == serial.ran == 4 and not on_dask.failed
    assert _metrics(on_dask) == _metrics(serial)
    assert all(status == "done" and attempts == 1
               for status, attempts, _ in _metrics(on_dask).values())
    # the seeds of the real job differ, so the comparison is not of constants
    real = [m for r in on_dask.records if r["job"] == "experiment" for m in [r["metrics"]]]
    assert real[0] != real[1]
    assert (tmp_path / "dask" / "cells.csv").read_text() != ""


def test_a_dying_worker_costs_only_its_cell(tmp_path) -> None:
    spec = parse_spec(f"""
seeds = [0, 1]
[[jobs]]
job = "{JOBS}:exit_once"
worlds = ["once"]
seeds = [0]
[[jobs]]
job = "{JOBS}:exit_always"
worlds = ["doomed"]
seeds = [0]
[[jobs]]
job = "{JOBS}:square"
worlds = ["x"]
[[jobs]]
job = "{JOBS}:cores"
""")
    once, doomed, *others = spec.cells()
    lines: list[str] = []
    result = run_sweep(spec, tmp_path, workers=2, progress=False, echo=lines.append)
    records = {r["id"]: r for r in result.records}
    # killed on its first attempt, retried once, done
    assert records[once.id]["status"] == "done" and records[once.id]["attempts"] == 2
    assert records[once.id]["metrics"] == {"value": 4.0, "nested.half": 0.0}
    # killed on both attempts: failed, and the sweep went on
    assert [r["id"] for r in result.failed] == [doomed.id]
    failure = json.loads((tmp_path / "cells" / f"{doomed.id}.failed.json").read_text())
    assert failure["attempts"] == 2 and "KilledWorker" in failure["error"]
    assert not (tmp_path / "cells" / f"{doomed.id}.json").exists()
    for cell in others:
        assert records[cell.id]["status"] == "done" and records[cell.id]["attempts"] == 1
    assert lines[-1].startswith("sweep: 5 done, 1 failed in ")
    # each worker is pinned to its own half of the cores (pinning.py), restarted ones too
    allowed = os.sched_getaffinity(0)
    if len(allowed) >= 2:
        pinned = [records[c.id]["metrics"] for c in others if c.job.endswith(":cores")]
        assert [m["cores"] for m in pinned] == [len(allowed) // 2] * 2


def test_worker_cores_are_equal_slices() -> None:
    assert worker_cores(0, 2, [0, 1, 2, 3]) == [0, 1]
    assert worker_cores(1, 2, [3, 2, 1, 0]) == [2, 3]
    assert worker_cores(2, 3, [0, 1, 2, 3, 4]) == [2]
    assert worker_cores(0, 3, [0, 1]) == []  # more workers than cores: no pinning
    assert worker_cores(5, 2, [0, 1]) == []
