"""The mission and the command line: ground truth, reports, configuration, real logs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fingerprint_slam.cli import main
from fingerprint_slam.io.mapfile import load_map
from fingerprint_slam.mission import perturb, revisit_episodes
from fingerprint_slam.mission import report as report_module
from fingerprint_slam.sim.world_file import load_world, save_world
from tests.conftest import shared_path
from tests.fingerprint_slam.slam.factories import random_fingerprint
from tests.pictures import unreadable_axes

REPORT_KEYS = ("world", "seed", "nodes", "rooms_visited", "paths", "localization_success",
               "localization_success_lenient", "ga_only_success", "ga_only_success_lenient",
               "per_room", "rooms_recognised", "strict_errors", "kidnappings",
               "kidnappings_recovered", "loop_closures",
               "loop_closures_detected", "false_merges", "mean_step_ms", "reference_score",
               "config")


def test_revisits_are_returns_to_places_passed_long_before():
    x = np.concatenate([np.arange(0, 10, 0.15), np.arange(10, 0, -0.15)])
    xy = np.column_stack([x, np.zeros_like(x)])
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    episodes = revisit_episodes(xy, travelled, radius=0.5, gap=8.0)
    # on the way back, from x < 6 on (8 m after passing it): one episode
    assert len(episodes) == 1
    start, stop = episodes[0]
    assert x[start] == pytest.approx(5.9, abs=0.2) and stop == len(x)


def test_perturbations_hide_a_sector_and_add_spurious_features():
    fp = random_fingerprint(np.random.default_rng(0), 30, 30)
    rng = np.random.default_rng(1)
    occluded = perturb(fp, rng, noise=False, occlusion=0.5)
    assert 0 < len(occluded) < len(fp)
    noisy = perturb(fp, rng, noise=True, occlusion=0.0)
    assert len(noisy) == len(fp) + 3


PICTURES: dict[str, object] = {}


@pytest.fixture(scope="module")
def quick_mission(tmp_path_factory):
    out = tmp_path_factory.mktemp("mission")
    world_file = out / "office.json"
    save_world(load_world("office"), world_file)  # --world takes a world-file path too

    def keep(figure, path, *args, **kwargs):  # the figure objects the mission writes
        PICTURES[Path(path).name] = figure
        return save(figure, path, *args, **kwargs)

    save = report_module.save_figure
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(report_module, "save_figure", keep)
        code = main(["mission", "--world", str(world_file), "--seed", "0", "--quick",
                     "--out", str(out / "run"), "--no-progress"])
    return code, out / "run"


def test_every_picture_of_the_mission_reads_without_the_code(quick_mission):
    assert set(PICTURES) == {"map.png", "node-regions.png", "belief.png", "entropy.png",
                             "fingerprints.png"}
    for name, figure in PICTURES.items():
        assert not unreadable_axes(figure), name
    strips = PICTURES["fingerprints.png"].get_axes()[0].get_legend()
    assert any(t.get_text().startswith("c: laser corner") for t in strips.get_texts())


def test_quick_mission_writes_the_report_the_pictures_and_the_map(quick_mission):
    code, out = quick_mission
    assert code == 0
    for name in ("report.md", "report.json", "map.json", "map.png", "node-regions.png",
                 "belief.png", "entropy.png", "fingerprints.png"):
        assert (out / name).stat().st_size > 0
    report = json.loads((out / "report.json").read_text())
    text = (out / "report.md").read_text()
    assert all(key in report for key in REPORT_KEYS)
    assert report["world"] == "office" and report["paths"] == 2
    # loop closing's reference score, calibrated on the exploration, lets every revisit of
    # the realistic building close its loop (with the fixed score 2 of the 3 closed)
    assert report["reference_score"] < 0.0
    assert report["loop_closures_detected"] == report["loop_closures"] == 3
    assert report["false_merges"] == 0
    # the headline figures are strict: never above the lenient ones
    assert 0.0 <= report["localization_success"] <= report["localization_success_lenient"] <= 1
    assert 0.0 <= report["ga_only_success"] <= report["ga_only_success_lenient"] <= 1.0
    assert report["kidnappings"] == 1
    per_path = report["per_path"]
    assert report["localization_success"] == pytest.approx(
        sum(p["correct"] for p in per_path) / sum(p["counted"] for p in per_path))
    errors = report["strict_errors"]
    assert errors["errors"] == sum(p["counted"] - p["correct"] for p in per_path)
    assert 0 <= errors["two_passes"] <= errors["margin_under_0.5m"] <= errors["errors"]
    # the ceiling the strict truth leaves an oracle with a position error: 1 at none, and
    # falling as the error grows (the paths retrace the mapping drive closely)
    ceiling = report["strict_ceiling"]
    assert ceiling["sigma_m"] == [0.01, 0.05, 0.1, 0.3]
    assert 1.0 >= ceiling["success"][0] >= ceiling["success"][-1] > 0.0
    assert 0.0 <= ceiling["nearest_reading_median_m"] < 0.5
    assert 0 < ceiling["truth_changes"] <= sum(p["counted"] for p in per_path)
    assert "The ceiling of the strict truth" in text
    # with the doors open the quick exploration enters rooms, each with a node of its own
    # and a loop through it (more than one node)
    assert report["exploration_doors"] == "open" and report["rooms_visited"] >= 1
    owned = {r: n for r, n in report["nodes_per_room"].items() if n}
    assert len(owned) == report["rooms_visited"] and max(owned.values()) >= 2
    rooms = report["per_room"]
    assert set(rooms) == {f"office-{k}" for k in range(1, 11)}
    assert sum(v["steps"] for v in rooms.values()) <= sum(p["counted"] for p in per_path)
    # 20 % of the office's 10 doors with a leaf change on each path, none the path passes
    assert report["doors_with_leaf"] == 10
    assert all(len(p["doors_changed"]) == 2 for p in per_path)
    assert report["doors_changed_share"] == pytest.approx(0.2)
    assert report["nodes"] == len(load_map(out / "map.json"))
    assert "| POMDP localization | 100% |" in text and "Kidnapping | 7/7" in text
    assert set(report["comparison"]) == {"original", "noise", "noise + 25% occlusion",
                                         "noise + 50% occlusion"}
    original = report["comparison"]["original"]
    assert report["route_success"] == original["route"]["success"]
    assert report["route_pomdp_success"] == original["pomdp"]["success"]
    assert set(report["route_ael_by_order"]) == {"first", "second", "third"}
    assert all(v >= 0 for v in report["route_ael_by_order"].values())
    assert report["route_success_by_order"]["third"] == report["route_success"]
    assert report["route_fit"]["validation_edges"] > 0  # fitted on the validation path
    assert "### Route consistency (paper 003)" in text
    errors = report["route_errors_by_order"]
    assert errors == original["route"]["errors_by_order"]
    assert "edges in error, w_norm < 1 (this run) | " + " | ".join(
        str(errors[k]) for k in ("first", "second", "third")) in text


def test_a_real_log_is_mapped_and_localized(tmp_path):
    log = shared_path("carmen/freiburg-079-corrected.log.gz")
    map_file = tmp_path / "fr079.json"
    assert main(["map", str(log), "--out", str(map_file), "--stop", "0.04",
                 "--no-progress"]) == 0
    topomap = load_map(map_file)
    assert len(topomap) >= 2 and topomap.meta["part"] == [0.0, 0.04]
    assert main(["localize", str(log), "--map", str(map_file), "--out", str(tmp_path / "loc"),
                 "--start", "0.0", "--stop", "0.04", "--no-progress"]) == 0
    report = json.loads((tmp_path / "loc" / "report.json").read_text())
    # the mapped stretch itself (other odometry noise), laser-only over the front half:
    # well above chance, though the start of the log looks alike for a while
    assert report["localization_success"] > 1.5 / len(topomap)
    assert report["readings"] > 20 and report["nodes"] == len(topomap)
