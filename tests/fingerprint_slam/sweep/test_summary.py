"""The summary over seeds, checked against a hand computation."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from fingerprint_slam.sweep import main_metrics, seed_statistics, summarize, write_summary


def _record(point: str, seed: int, metrics: dict | None, status: str = "done",
            scale: float = 1.0) -> dict:
    return {"id": f"{point}-s{seed}", "point": point, "job": "pkg.jobs:square",
            "input": "a", "seed": seed, "overrides": {"scale": scale}, "status": status,
            "attempts": 1, "wall_s": 0.5 + seed, "metrics": metrics}


def test_mean_std_and_t_interval_by_hand() -> None:
    # values 1, 2, 6: mean 3, squares of deviations 4 + 1 + 9 = 14, std √(14 / 2) = √7;
    # t(0.975, 2) = 4.302652729749464 (tables: 4.303), half-width t · √7 / √3
    mean, std, low, high = seed_statistics([1.0, 2.0, 6.0])
    half = 4.302652729749464 * math.sqrt(7.0) / math.sqrt(3.0)
    assert mean == pytest.approx(3.0)
    assert std == pytest.approx(math.sqrt(7.0))
    assert (low, high) == (pytest.approx(3.0 - half), pytest.approx(3.0 + half))
    # two values 0 and 1: std √(1/2), t(0.975, 1) = 12.706204736174707
    mean, std, low, high = seed_statistics([0, 1])
    assert high - mean == pytest.approx(12.706204736174707 * math.sqrt(0.5) / math.sqrt(2))


def test_one_seed_has_no_spread_and_none_has_nothing() -> None:
    mean, std, low, high = seed_statistics([4.0, None, float("nan")])
    assert mean == 4.0 and all(math.isnan(v) for v in (std, low, high))
    assert all(math.isnan(v) for v in seed_statistics([]))
    # equal values: a zero spread, the interval of one point
    assert seed_statistics([2.0, 2.0]) == (2.0, 0.0, 2.0, 2.0)


def test_summary_rows_are_grid_points_over_their_seeds(tmp_path) -> None:
    records = [_record("p1", 0, {"x": 1.0, "y": 5}), _record("p1", 1, {"x": 2.0, "y": 5}),
               _record("p1", 2, {"x": 6.0}), _record("p2", 0, {"x": 10.0}, scale=2.0),
               _record("p2", 1, None, status="failed", scale=2.0)]
    table = summarize(records)
    assert list(table["point"]) == ["p1", "p2"]
    p1, p2 = table.to_dict("records")
    assert (p1["n"], p1["failed"], p2["n"], p2["failed"]) == (3, 0, 1, 1)
    assert p1["x.mean"] == pytest.approx(3.0) and p1["x.std"] == pytest.approx(math.sqrt(7))
    assert p1["y.mean"] == 5 and p1["y.std"] == 0.0  # two of the seeds have y
    assert p1["wall_s.mean"] == pytest.approx(1.5)
    assert p2["x.mean"] == 10.0 and math.isnan(p2["x.std"])
    assert p2["override.scale"] == 2.0

    files = write_summary(tmp_path, records, ["x"])
    csv_text = files["csv"].read_text()
    assert "nan" not in csv_text.lower()  # one seed: empty cells, never the text NaN
    back = pd.read_csv(files["csv"])
    assert back.loc[1, "x.mean"] == 10.0 and pd.isna(back.loc[1, "x.std"])
    md = files["md"].read_text()
    half = 4.302652729749464 * math.sqrt(7.0) / math.sqrt(3.0)
    assert f"| square a scale=1.0 | 3 | 0 | 3 ± {half:.4g} |" in md
    assert "| square a scale=2.0 | 1 | 1 | 10 |" in md
    assert files["png"].read_bytes().startswith(b"\x89PNG")


def test_main_metrics_are_the_specs_or_the_jobs_defaults() -> None:
    mission = {**_record("m", 0, {"nodes": 3, "localization_success": 0.9,
                                  "mean_step_ms": 2.0}), "job": "mission"}
    own = _record("f", 0, {"a": 1, "b": 2, "c": 3, "d": 4, "e": 5})
    assert main_metrics([mission]) == ["localization_success", "mean_step_ms"]
    assert main_metrics([own]) == ["a", "b", "c", "d"]
    assert main_metrics([mission, own], ["e", "nodes", "absent"]) == ["e", "nodes"]


def test_a_summary_of_failures_only_still_writes_its_files(tmp_path) -> None:
    files = write_summary(tmp_path, [_record("p", 0, None, status="failed")])
    assert summarize([_record("p", 0, None, status="failed")])["failed"].tolist() == [1]
    assert files["png"].exists() and "| square a scale=1.0 | 0 | 1 |" in files["md"].read_text()
