"""The table reproductions: output shape, and the acceptance bounds the issue sets."""

from __future__ import annotations

import json

import numpy as np

from fingerprint_slam.experiments import run_experiment
from fingerprint_slam.experiments.table4_1 import run as run_4_1
from fingerprint_slam.experiments.table5 import confusion_matrix, run_5_1, run_5_2, run_5_3
from fingerprint_slam.vocabulary import DOORS, STRUCTURES
from tests.pictures import unreadable_axes


def test_table_4_1_reaches_the_thesis_lower_figures() -> None:
    table = run_4_1(seed=0, quick=True)
    rates = table.headline["rates"]
    assert set(rates) == {"3", "5"} and set(rates["3"]) == {"5", "25"}
    # the issue's bound: k = 3 ≥ 81.5 % and k = 5 ≥ 98.5 % for N ≥ 25
    assert rates["3"]["25"] >= 0.815
    assert rates["5"]["25"] >= 0.985
    assert all(1.0 <= r <= 10.0 for by_n in table.headline["mean_rank"].values()
               for r in by_n.values())
    assert len(table.rows) == 4


def test_structures_and_doors_reach_the_issue_bounds() -> None:
    structures = run_5_1(seed=0)
    doors = run_5_2(seed=0)
    assert np.asarray(structures.headline["confusion"]).shape == (7, 7)
    assert np.asarray(doors.headline["confusion"]).shape == (5, 5)
    np.testing.assert_allclose(np.sum(doors.headline["confusion"], axis=1), 1.0)
    assert structures.headline["average"] >= 0.90
    assert doors.headline["average"] >= 0.80


def test_table_5_3_counts_add_up() -> None:
    table = run_5_3(seed=1, quick=True)
    h = table.headline
    assert h["tests"] == 50
    assert h["recognized"] + h["satisfactory"] + h["false"] == 1.0
    assert h["recognized"] > 0.6


def test_confusion_matrix_by_hand() -> None:
    m = confusion_matrix(["a", "a", "b"], ["a", "b", "b"], ["a", "b"])
    np.testing.assert_allclose(m, [[0.5, 0.5], [0.0, 1.0]])


def test_run_experiment_writes_markdown_csv_json(tmp_path) -> None:
    paths = run_experiment("table5.2", seed=3, out=tmp_path, quick=True)
    assert {p.name for p in paths.values()} == {
        "table5.2.md", "table5.2.csv", "table5.2.json", "table5.2.png"
    }
    assert paths["png"].read_bytes().startswith(b"\x89PNG")
    payload = json.loads(paths["json"].read_text())
    assert set(payload) >= {"average", "confusion", "protocol"}
    assert len(payload["confusion"]) == len(DOORS)
    assert paths["md"].read_text().startswith("# Table 5.2")
    assert paths["csv"].read_text().count("\n") == len(DOORS) + 2
    assert len(STRUCTURES) == 7


def test_table_4_7_compares_the_four_matchers() -> None:
    from fingerprint_slam.experiments.table4_7 import METHODS, run

    table = run(seed=0, quick=True)
    methods = table.headline["methods"]
    assert set(methods) == set(METHODS)
    assert table.headline["tests"] == 9
    for name, figures in methods.items():
        assert 0.0 <= figures["right"] <= 1.0
        assert 1.0 <= figures["mean_rank"] <= 3.0, name
    # three rooms: every matcher must do better than chance
    assert methods["global_alignment"]["right"] > 1 / 3
    assert methods["global_alignment_uncertainty"]["right"] > 1 / 3


def test_every_table_picture_names_its_classes_and_axes() -> None:
    tables = {"table4.1": run_4_1(seed=0, quick=True), "table5.2": run_5_2(seed=3, quick=True)}
    for name, table in tables.items():
        figure = table.plot()
        assert not unreadable_axes(figure), name
    axes = tables["table5.2"].plot().get_axes()[0]
    ticks = [t.get_text() for t in axes.get_xticklabels()]
    assert all(any(c.isalpha() for c in t) for t in ticks) and len(ticks) == 5  # class names
