"""``fpslam evaluate-log`` end to end on a small real log: every figure of the report,
both place models side by side, the pictures and a configuration that repeats the run."""

from __future__ import annotations

import json

from fingerprint_slam.cli import main
from fingerprint_slam.mission.config import load_config
from fingerprint_slam.mission.log_eval import LogConfig
from tests.conftest import shared_path

FRACTIONS = ("coverage", "chance", "success_localizable", "success_same_half",
             "descriptor_only_success", "loop_recall_at_99", "loop_recall_at_100",
             "loop_recall_at_99_appearance", "loop_recall_at_100_appearance",
             "unmapped_belief_localizable", "unmapped_belief_elsewhere")
COUNTS = ("map_nodes", "loops_closed", "false_merges")


def test_evaluate_log_writes_the_figures_of_both_place_models(tmp_path):
    log = shared_path("carmen/orebro-corrected.log.gz")
    out = tmp_path / "orebro"
    assert main(["evaluate-log", str(log), "--out", str(out), "--no-progress"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["log"].endswith("orebro-corrected.log.gz")
    assert report["place_model"] == "laser-submap"
    assert set(report["by_model"]) == {"laser-submap", "fingerprint"}
    for figures in (report, *report["by_model"].values()):
        for key in FRACTIONS:
            assert figures[key] is None or 0.0 <= figures[key] <= 1.0, key
        for key in COUNTS:
            assert isinstance(figures[key], int) and figures[key] >= 0, key
        assert figures["mean_step_ms"] > 0 and figures["readings"] > 50
        assert figures["chance"] == 1.0 / figures["split_nodes"]
    for name in ("report.md", "loop_closure.png", "map.png", "localization.png"):
        assert (out / name).stat().st_size > 0
    text = (out / "report.md").read_text()
    assert "| laser-submap | fingerprint |" in text and "k_R = 2e-05 m" in text
    assert "by appearance alone" in text and "3.0 σ" in text
    assert "UNMAPPED state, entered at 0.05 per metre" in text
    assert load_config(out / "config.toml", cls=LogConfig) == LogConfig()
