"""The report of ``fpslam evaluate-log``: report.json, report.md, config.toml, pictures.

report.json holds the primary place model's figures at the top level (fractions in
[0, 1]: ``coverage``, ``chance``, ``success_localizable``, ``success_same_half``,
``descriptor_only_success``, ``unmapped_belief_localizable`` and
``unmapped_belief_elsewhere`` (the localizer's mean P(UNMAPPED) on the localizable query
steps and on the others), ``loop_recall_at_99``, ``loop_recall_at_100`` and the same
by appearance alone, ``loop_recall_at_99_appearance`` and ``loop_recall_at_100_appearance``;
counts ``map_nodes``, ``loops_closed``, ``false_merges``; ``mean_step_ms``), the same for every
place model compared under ``by_model``, the odometry noise and the configuration.
"""

from __future__ import annotations

import json
from pathlib import Path

from matplotlib.figure import Figure

from fingerprint_slam.experiments.report import markdown_table
from fingerprint_slam.io.atomic import atomic_write_text
from fingerprint_slam.mission.config import config_to_dict, config_to_toml
from fingerprint_slam.mission.report import json_value
from fingerprint_slam.plots import plot_map, save_figure
from fingerprint_slam.sensors import Odometry

__all__ = ["log_report_markdown", "write_log_report"]

_ROWS = (
    ("readings (every Δd of travel)", "readings", "{}"),
    ("distance", "distance_m", "{:.0f} m"),
    ("coverage (query steps within 1 m and 45° of a mapped reading)", "coverage", "pct"),
    ("chance (1 / nodes of the half map)", "chance", "pct"),
    ("success after convergence, localizable steps", "success_localizable", "pct"),
    ("success on the mapped half (other odometry noise)", "success_same_half", "pct"),
    ("the place model's scores alone, localizable steps", "descriptor_only_success", "pct"),
    ("mean P(UNMAPPED), localizable steps", "unmapped_belief_localizable", "pct"),
    ("mean P(UNMAPPED), the other query steps", "unmapped_belief_elsewhere", "pct"),
    ("converged after", "converged_after_m", "{} m"),
    ("mean step (description, matching, belief update)", "mean_step_ms", "{:.1f} ms"),
    ("loop-closure queries with a true match", "loop_queries", "{}"),
    ("loop-closure recall at 95 % precision", "loop_recall_at_95", "{:.3f}"),
    ("loop-closure recall at 99 % precision", "loop_recall_at_99", "{:.3f}"),
    ("loop-closure recall at 100 % precision", "loop_recall_at_100", "{:.3f}"),
    ("the same at 99 % by appearance alone (no heading gate)",
     "loop_recall_at_99_appearance", "{:.3f}"),
    ("the same at 100 % by appearance alone", "loop_recall_at_100_appearance", "{:.3f}"),
    ("nodes of the map with loop closing", "map_nodes", "{}"),
    ("loops closed", "loops_closed", "{}"),
    ("false merges", "false_merges", "{}"),
)


def _cell(value, fmt: str) -> str:
    if value is None:
        return "—"
    return f"{100 * value:.1f} %" if fmt == "pct" else fmt.format(value)


def _loop_gates(c: dict) -> str:
    """The sentence on the odometric tests of a loop-closure match (LogConfig ``c``)."""
    tests = []
    if c.get("heading_gate") is not None:
        tests.append(f"whose relative heading differs from the odometry's by more than "
                     f"{c['heading_gate']} σ (eq. 2.2's heading variance over the travel "
                     f"between the two readings, plus ({c['heading_floor_deg']}°)² for the "
                     "match)")
    if c.get("position_gate") is not None:
        tests.append(f"whose relative position lies farther than Mahalanobis distance "
                     f"{c['position_gate']} from the odometry's (eq. 2.4's covariance between "
                     f"the two readings, plus ({c['position_floor_m']} m)² for the match)")
    if not tests:
        return "appearance alone. "
    return ("a match " + ", or ".join(tests) + " is not a detection, and the figures by "
            "appearance alone leave the odometry out. ")


def log_report_markdown(report: dict) -> str:
    """The report in Markdown: the figures of every place model side by side."""
    models = list(report["by_model"])
    rows = tuple((label, *(_cell(report["by_model"][m].get(key), fmt) for m in models))
                 for label, key, fmt in _ROWS)
    odo = report["odometry_noise"]
    c = report["config"]
    motion = c["slam"]["localizer"]["motion"]
    return "\n".join([
        f"# Real-log evaluation: `{Path(report['log']).name}`",
        "",
        markdown_table(("", *models), rows),
        "",
        "Protocol (the same for every log and model): the log is sampled every "
        f"{c['slam']['mapping']['delta_d']} m of travel; odometry is made from the logged "
        f"(pose-corrected) trajectory with the noise of eq. 2.2 (k_R = {odo['k_right_m']} m, "
        f"k_L = {odo['k_left_m']} m, wheelbase {odo['wheelbase_m']} m, seed {c['seed']}); "
        "the truth only scores. The "
        f"first {100 * c['split']:.0f} % of the readings are mapped off-line and the rest "
        "localized globally from a uniform belief; a step is localizable when a mapped "
        f"reading lies within {c['radius_m']} m and {c['heading_deg']}° of it, and right when "
        f"the most probable node has a mapping reading within {c['radius_m']} m of the robot; "
        "success is counted from the first step whose entropy is under the confidence level. "
        + (f"The POMDP has an UNMAPPED state, entered at {motion['exit_rate']} per metre of "
           f"travel and left at {motion['return_rate']} per metre, whose observation is the "
           "place model's reference score. " if motion.get("exit_rate") is not None else "")
        + "Loop closure: every reading's best match among the readings more than "
        f"{c['loop_gap_m']} m of travel earlier, a true detection within {c['radius_m']} m "
        f"and {c['heading_deg']}°; "
        + _loop_gates(c)
        + f"A merge of readings more than {c['false_merge_m']} m apart is false.",
        "",
        "![loop closure](loop_closure.png)",
        "",
        "![map](map.png)",
        "",
        "![localization](localization.png)",
        "",
        "The configuration is in `config.toml` and under `config` in report.json.",
        "",
    ])


def _figures(out: Path, by_model: dict) -> None:
    fig = Figure(figsize=(6, 4.5))
    ax = fig.subplots()
    for name, r in by_model.items():
        a = r["arrays"]
        ax.plot(a["recall"], a["precision"], label=name)
    ax.set(xlabel="recall", ylabel="precision", xlim=(0, 1), ylim=(0, 1.02),
           title="all-vs-all loop closure")
    ax.legend(loc="lower left")
    save_figure(fig, out / "loop_closure.png")
    primary = next(iter(by_model.values()))
    a = primary["arrays"]
    result, whole = a["result"], a["whole"]
    if result is not None:
        ax = plot_map(result.topomap, path=whole.true_poses,
                      title=f"{primary['place_model']}: the map with loop closing over the "
                            "logged trajectory")
        ax.set(xlabel="x (m)", ylabel="y (m)")
        save_figure(ax.figure, out / "map.png")
    fig = Figure(figsize=(7, 6))
    ax = fig.subplots()
    queries, right, counted = a["queries"], a["right"], a["counted"]
    xy = queries.true_poses[:, :2]
    ax.plot(*whole.true_poses[:, :2].T, color="0.8", lw=0.6, label="the whole log")
    ax.plot(*xy[~counted].T, ".", ms=2, color="0.5", label="query, not localizable")
    ax.plot(*xy[counted & right].T, ".", ms=4, color="tab:green", label="right")
    ax.plot(*xy[counted & ~right].T, "x", ms=5, color="tab:red", label="wrong")
    ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal",
           title=f"{primary['place_model']}: localization of the second part")
    ax.legend(loc="best", fontsize=7)
    save_figure(fig, out / "localization.png")


def write_log_report(out: Path, log: Path, config, by_model: dict, odometry: Odometry
                     ) -> dict:
    """Write the report, configuration and pictures under ``out`` (created now); returns
    the report's JSON object."""
    figures = {name: {k: v for k, v in r.items() if k != "arrays"}
               for name, r in by_model.items()}
    primary = next(iter(figures.values()))
    report = {"log": str(log), **primary, "by_model": figures,
              "odometry_noise": {"k_right_m": odometry.k_right, "k_left_m": odometry.k_left,
                                 "wheelbase_m": odometry.wheelbase},
              "config": config_to_dict(config)}
    out.mkdir(parents=True, exist_ok=True)
    _figures(out, by_model)
    atomic_write_text(out / "config.toml", config_to_toml(config))
    atomic_write_text(out / "report.json", json.dumps(report, indent=1, default=json_value)
                      + "\n")
    atomic_write_text(out / "report.md", log_report_markdown(report))
    return report
