"""Sweeps run serially (in-process): the files of a sweep folder, retries, reruns, and one
real cell."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from fingerprint_slam.experiments import run_experiment
from fingerprint_slam.sweep import parse_spec, run_sweep

JOBS = "tests.fingerprint_slam.sweep.jobs"


def _spec(body: str, seeds: str = "[0, 1]"):
    return parse_spec(f"seeds = {seeds}\n{body}", "test.toml")


SQUARES = f"""
[[jobs]]
job = "{JOBS}:square"
worlds = ["ab"]
[jobs.overrides]
scale = [1.0, 3.0]
"""


def test_a_serial_sweep_writes_every_file(tmp_path) -> None:
    spec = _spec(SQUARES)
    result = run_sweep(spec, tmp_path, serial=True, progress=False)
    assert (result.ran, result.skipped, result.failed) == (4, 0, ())
    assert (tmp_path / "spec.toml").read_text() == spec.text
    for cell in spec.cells():
        record = json.loads((tmp_path / "cells" / f"{cell.id}.json").read_text())
        scale = cell.override_dict()["scale"]
        assert record["status"] == "done" and record["attempts"] == 1
        assert record["metrics"] == {"value": scale * cell.seed ** 2 + 2,
                                     "nested.half": cell.seed / 2}
        assert record["seed"] == cell.seed and record["overrides"] == {"scale": scale}
        assert record["wall_s"] >= 0
    cells = pd.read_csv(tmp_path / "cells.csv")
    assert list(cells.columns[:9]) == ["id", "point", "job", "input", "seed", "status",
                                       "attempts", "wall_s", "error"]
    assert list(cells["id"]) == [c.id for c in spec.cells()]
    assert {"override.scale", "value", "nested.half"} <= set(cells.columns)
    summary = pd.read_csv(tmp_path / "summary.csv")
    assert len(summary) == 2 and list(summary["n"]) == [2, 2]
    assert list(summary["value.mean"]) == [2.5, 3.5]
    assert (tmp_path / "summary.md").exists() and (tmp_path / "summary.png").exists()


def test_a_rerun_runs_nothing_new(tmp_path) -> None:
    spec = _spec(SQUARES)
    run_sweep(spec, tmp_path, serial=True, progress=False)
    files = sorted((tmp_path / "cells").iterdir())
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in files}
    lines: list[str] = []
    # not serial: with nothing to run no cluster is started either
    again = run_sweep(spec, tmp_path, progress=False, echo=lines.append)
    assert (again.ran, again.skipped) == (0, 4)
    assert lines == ["sweep: 4 cells, 4 done before, 0 to run"]
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes())
             for p in sorted((tmp_path / "cells").iterdir())}
    assert after == before
    assert len(again.records) == 4 and all(r["status"] == "done" for r in again.records)
    # a grown grid runs only its new cells
    grown = run_sweep(_spec(SQUARES, "[0, 1, 2]"), tmp_path, serial=True, progress=False)
    assert (grown.ran, grown.skipped) == (2, 4)


def test_a_cell_that_raises_once_is_retried_and_one_that_always_raises_fails(tmp_path):
    spec = _spec(f"""
[[jobs]]
job = "{JOBS}:raise_once"
worlds = ["a"]
[[jobs]]
job = "{JOBS}:raise_always"
worlds = ["b"]
seeds = [5]
""", "[0]")
    result = run_sweep(spec, tmp_path, serial=True, progress=False)
    flaky, doomed = spec.cells()
    record = json.loads((tmp_path / "cells" / f"{flaky.id}.json").read_text())
    assert record["status"] == "done" and record["attempts"] == 2
    assert [r["id"] for r in result.failed] == [doomed.id]
    failure = json.loads((tmp_path / "cells" / f"{doomed.id}.failed.json").read_text())
    assert failure["attempts"] == 2
    assert failure["error"] == "ValueError: seed 5 cannot be used"
    assert "Traceback" in failure["details"] and "about to fail" in failure["details"]
    assert not (tmp_path / "cells" / f"{doomed.id}.json").exists()
    cells = pd.read_csv(tmp_path / "cells.csv")
    assert list(cells["status"]) == ["done", "failed"]
    assert cells.loc[1, "error"] == "ValueError: seed 5 cannot be used"


def test_a_rerun_retries_the_failed_cells(tmp_path) -> None:
    block = tmp_path / "block"
    block.write_text("")
    spec = _spec(f"""
[[jobs]]
job = "{JOBS}:raise_while"
worlds = ["a"]
[jobs.overrides]
block = "{block}"
""", "[0]")
    out = tmp_path / "sweep"
    first = run_sweep(spec, out, serial=True, progress=False)
    (cell,) = spec.cells()
    assert len(first.failed) == 1 and (out / "cells" / f"{cell.id}.failed.json").exists()
    block.unlink()
    second = run_sweep(spec, out, serial=True, progress=False)
    assert (second.ran, second.skipped, second.failed) == (1, 0, ())
    assert not (out / "cells" / f"{cell.id}.failed.json").exists()
    assert json.loads((out / "cells" / f"{cell.id}.json").read_text())["attempts"] == 1


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_one_real_cell_gives_the_numbers_of_its_report(tmp_path) -> None:
    spec = _spec('[[jobs]]\njob = "experiment"\nexperiments = ["table5.3"]\nquick = true\n',
                 "[3]")
    result = run_sweep(spec, tmp_path / "sweep", serial=True, progress=False)
    (record,) = result.records
    assert record["status"] == "done", record
    paths = run_experiment("table5.3", seed=3, out=tmp_path / "direct", quick=True)
    report = json.loads(paths["json"].read_text())
    numbers = {k: v for k, v in report.items()
               if isinstance(v, int | float) and not isinstance(v, bool)}
    assert numbers and all(record["metrics"][k] == v for k, v in numbers.items())
    assert "protocol" not in record["metrics"] and "title" not in record["metrics"]
    assert (tmp_path / "sweep" / "runs" / record["id"] / "table5.3.json").exists()
