"""The place-model seam: a second place model, written here, runs a whole short mission
chosen by one line of a TOML file, without a change to the library."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from fingerprint_slam.cli import main
from fingerprint_slam.io.mapfile import load_map
from fingerprint_slam.mission import load_config
from fingerprint_slam.place import NodeSummary, PlaceModel, Reading

BINS = np.linspace(0.0, 8.0, 17)


@dataclass(frozen=True)
class RangeHistogramModel:
    """A trivial laser place model: the histogram of a scan's ranges (rotation invariant),
    matched by the L1 distance d of two histograms, s = −d / scale."""

    sharpness: float = 1.0
    scale: float = 0.25
    name: str = "range-histogram"
    reference_score: float = -1.0

    def start(self) -> None:
        return None

    def describe(self, state: None, reading: Reading) -> tuple[None, np.ndarray]:
        ranges = np.asarray(reading.scan.ranges)[reading.scan.valid]
        hist = np.histogram(ranges, BINS)[0].astype(float)
        return None, hist / max(hist.sum(), 1.0)

    def _score(self, a: np.ndarray, b: np.ndarray) -> float:
        return -float(np.abs(a - b).sum()) / self.scale

    def summarize(self, descriptors: Sequence[np.ndarray]) -> NodeSummary:
        d = np.array([[self._score(a, b) for b in descriptors] for a in descriptors])
        medoid = int(np.argmax(d.sum(axis=1)))
        return NodeSummary(descriptors[medoid], None, medoid)

    def views(self, topomap, exemplars: int | None = None) -> list[list[np.ndarray]]:
        count = 2 if exemplars is None else exemplars
        return [[node.mean, *node.members[:: max(1, len(node.members) // max(count, 1))][:count]]
                for node in topomap.nodes]

    def refresh(self, views, topomap):
        return [[node.mean, *v[1:]] for node, v in zip(topomap.nodes, views, strict=True)]

    def scores(self, views, descriptor: np.ndarray) -> np.ndarray:
        return np.array([max(self._score(descriptor, v) for v in node) for node in views])

    def dissimilarity(self, descriptor, references) -> float:
        return 1.0 - float(np.exp(max(self._score(descriptor, r) for r in references)))

    def update(self, node, descriptor) -> None:
        return None

    def relative_pose(self, descriptor, node) -> None:
        return None

    def category(self, descriptor) -> None:
        return None

    def with_sharpness(self, sharpness: float) -> RangeHistogramModel:
        return replace(self, sharpness=float(sharpness))

    def to_json(self, descriptor: np.ndarray) -> list[float]:
        return [float(x) for x in descriptor]

    def from_json(self, value: Any, where: str) -> np.ndarray:
        return np.asarray(value, dtype=float)


def test_the_trivial_model_is_a_place_model():
    assert isinstance(RangeHistogramModel(), PlaceModel)


def test_a_short_mission_runs_with_a_place_model_chosen_in_toml(tmp_path):
    config = tmp_path / "mission.toml"
    config.write_text(
        'camera = false\n'
        'realism_preset = "clean"\n'  # the seam is under test, not the building
        '[slam.place]\n'
        'model = "tests.fingerprint_slam.mission.test_place_seam:RangeHistogramModel"\n'
        '[slam.mapping]\ntheta = 0.5\n'
        '[calibration]\ntheta = false\n'
        '[evaluation]\npaths = 1\nkidnappings = 0\nexplore_regions = 3\n'
        'min_path_length_m = 3.0\n')
    assert load_config(config).slam.place.build().name == "range-histogram"
    out = tmp_path / "run"
    assert main(["mission", "--config", str(config), "--quick", "--out", str(out),
                 "--no-progress"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["config"]["slam"]["place"]["model"].endswith(":RangeHistogramModel")
    assert "RangeHistogramModel" in report["place_model"]
    assert report["nodes"] >= 2 and 0.0 <= report["localization_success"] <= 1.0
    assert set(report["comparison"]) == {"original"}  # no fingerprints to perturb
    topomap = load_map(out / "map.json")  # its descriptors through the model's codec
    assert isinstance(topomap.nodes[0].mean, np.ndarray) and len(topomap) == report["nodes"]
    # the report's configuration repeats the run
    again = load_config(out / "config.toml")
    assert again == load_config(out / "config.toml") and again.evaluation.paths == 1
