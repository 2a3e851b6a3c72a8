"""The mission report: figures, Markdown with Table 1 of paper 001 side by side, pictures.

:func:`write_mission` writes ``report.json`` (every figure and the whole configuration
tree), ``report.md``, ``config.toml`` (the tree again, which ``fpslam mission --config``
reads back to repeat the run), the map file and the pictures, creating the output folder
only then.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from fingerprint_slam.experiments.report import markdown_table
from fingerprint_slam.fingerprint import Fingerprint
from fingerprint_slam.io.atomic import atomic_write_text
from fingerprint_slam.io.mapfile import save_map
from fingerprint_slam.mission.config import config_to_dict, config_to_toml
from fingerprint_slam.plots import (
    plot_beliefs,
    plot_entropy,
    plot_fingerprints,
    plot_map,
    save_figure,
)

__all__ = ["PAPER_TABLE_1", "json_value", "report_markdown", "route_summary", "summary",
           "write_mission", "write_report"]

#: Table 1 of paper 001 (indoor localization with POMDP)
PAPER_TABLE_1 = {
    "fingerprints": "1024 samples",
    "distance": "250 m",
    "scenarios": "10/10",
    "kidnapping": "7/7",
    "ga": "81%",
    "pomdp": "100%",
    "loops": "5/5",
}


def summary(config, setup, explore, slam, topomap, loops, records, scores, comparison,
            theta, beta, timings) -> dict:
    """The report's JSON object (see :func:`report_markdown` for what each figure means)."""
    kinds = {r.id: r.kind for r in setup.world.regions}
    rooms = sorted(r for r, k in kinds.items() if k == "room")
    visited_rooms = sorted({lab for lab in explore.labels if lab in rooms})
    labels = [n.label for n in topomap.nodes]
    steps = sum(s["steps"] for s in scores)
    ms = np.concatenate([rec["ms"] + rec["drive"].extract_ms for rec in records])
    recovered = [r for s in scores for r in s["recovered"]]
    return {
        "world": setup.world.name,
        "seed": config.seed,
        "quick": config.quick,
        "nodes": len(topomap),
        "edges": len(topomap.edges),
        "rooms": len(rooms),
        "rooms_visited": len(visited_rooms),
        "nodes_per_visited_room": {r: labels.count(r) for r in visited_rooms},
        "corridor_nodes": sum(1 for lab in labels if lab is not None and kinds.get(lab) in
                              ("corridor", "crossing", "hallway", "outdoor")),
        "exploration_m": round(float(explore.travelled[-1]), 2),
        "exploration_samples": len(explore),
        "paths": len(records),
        "samples": steps,
        "distance_m": round(float(sum(rec["drive"].travelled[-1] for rec in records)), 2),
        "localization_success": sum(s["correct"] for s in scores)
        / max(1, sum(s["counted"] for s in scores)),
        "ga_only_success": sum(s["ga_correct"] for s in scores) / max(1, steps),
        "localization_success_nearest": sum(s["correct_nearest"] for s in scores)
        / max(1, sum(s["counted"] for s in scores)),
        "ga_only_success_nearest": sum(s["ga_correct_nearest"] for s in scores) / max(1, steps),
        "scenarios_successful": sum(1 for s in scores if s["converged_at"] < s["steps"]
                                    and s["final_correct"]),
        "kidnappings": len(recovered),
        "kidnappings_recovered": int(sum(recovered)),
        "loop_closures": len(loops["episodes"]),
        "loop_closures_detected": int(sum(loops["detected"])),
        "loops_closed": len(loops["events"]),
        "false_merges": len(loops["false"]),
        "mean_step_ms": float(ms.mean()),
        "map_updates": int(sum(s["updates"] for s in scores)),
        "theta": theta,
        "sharpness": beta,
        "per_path": scores,
        "loops": loops,
        "comparison": comparison,
        **route_summary(comparison),
        "timings_s": {k: round(v, 1) for k, v in timings.items()},
        "fingerprints_png": all(isinstance(n.mean, Fingerprint) for n in topomap.nodes),
        "place_model": repr(setup.model),
        "config": config_to_dict(config),
    }


def route_summary(comparison: dict) -> dict:
    """The route-consistency figures of the original condition: ``route_success`` (strict)
    beside ``route_pomdp_success`` (the POMDP's, same drives and places), the lenient ones,
    ``route_ael_by_order`` (first, second, third order: W'_1, W'_12, W'_123, paper 003's
    Fig. 11), the same without the continuity modification (W_1, W_12, W_123) and
    ``route_fit`` (the hyperparameters fitted on the validation path)."""
    c = comparison["original"]
    return {
        "route_success": c["route"]["success"],
        "route_pomdp_success": c["pomdp"]["success"],
        "route_success_lenient": c["route"]["success_lenient"],
        "route_pomdp_success_lenient": c["pomdp"]["success_lenient"],
        "route_places": c["route"]["total"],
        "route_ael_by_order": dict(c["route"]["ael_by_order"]),
        "route_ael_by_order_no_continuity": dict(c["route"]["ael_by_order_no_continuity"]),
        "route_fit": dict(c["route"]["fit"]),
        "route_diagnosis": dict(c["route"]["diagnosis"]),
    }


def _route_markdown(r: dict) -> list[str]:
    fit = r["route_fit"]
    ael = r["route_ael_by_order"]
    d = r["route_diagnosis"]
    fitted = ("fitted on the validation path over its "
              f"{fit['validation_edges']} edges, fewest misses (errors and ties: "
              f"{fit.get('validation_misses')}) then least AEL "
              f"({fit['validation_ael']:.2f})"
              if fit["validation_ael"] is not None else "as configured (no validation fit)")
    return [
        "### Route consistency (paper 003)",
        "",
        f"Strict success {_pct(r['route_success'])} against the POMDP's "
        f"{_pct(r['route_pomdp_success'])} at the same {r['route_places']} observed places "
        f"(lenient: {_pct(r['route_success_lenient'])} and "
        f"{_pct(r['route_pomdp_success_lenient'])}); order {fit['order']}, α = "
        f"{fit['alpha']:g}, γ₁ = {fit['gamma']:g}, γ₂ = {fit['gamma_objects']:g}, "
        f"K₁ = {fit['k1']:g}, K₂ = {fit['k2']:g}, {fitted}.",
        "",
        markdown_table(("", "W'_1", "W'_12", "W'_123"),
                       (("AEL, W' (this run)", round(ael["first"], 2), round(ael["second"], 2),
                         round(ael["third"], 2)),
                        ("AEL, W without continuity (this run)",
                         *(round(r["route_ael_by_order_no_continuity"][k], 2)
                           for k in ("first", "second", "third"))),
                        ("AEL (paper 003, test sequence 1)", 0.90, 0.37, 0.32))),
        "",
        "Where the route model cannot follow the truth: of the "
        f"{d['edges']} observed edges, {d['true_move_not_in_map']} join true nodes that are "
        "neither equal nor adjacent in the map (the drive's segmentation into places does "
        "not match the map's nodes, so no route of the map is the real one); of "
        f"{d['turns']} true routes of two moves, the encoders' turn rejects "
        f"{d['true_turn_rejected']}; the place model ranks the true node first at "
        f"{d['place_model_first']} of {d['places']} observed places. The POMDP uses "
        "every reading and its motion model; the route model one match per observed place "
        "(its readings averaged) and nothing of the readings between places.",
        "",
    ]


def _figures(out: Path, setup, explore, slam, topomap, records, confident: float) -> None:
    """map.png, belief.png, entropy.png and, for fingerprints, fingerprints.png."""
    ax = plot_map(topomap, setup.geometry, path=explore.true_poses)
    save_figure(ax.figure, out / "map.png")
    rec = records[0]
    ax = plot_beliefs(rec["beliefs"], rec["truth"], title="belief over the nodes, path 1")
    save_figure(ax.figure, out / "belief.png")
    fig = Figure(figsize=(12, 6))
    top, bottom = fig.subplots(2, 1)
    plot_entropy(rec["entropy"], {"kidnapping": rec["drive"].kidnapped}, threshold=confident,
                 ax=top, title="entropy of the belief, path 1")
    plot_entropy(slam.entropy, {"loop closed": [e.step for e in slam.events]}, ax=bottom,
                 title="entropy while mapping (exploration)")
    fig.tight_layout()
    save_figure(fig, out / "entropy.png")
    nodes = topomap.nodes[: min(10, len(topomap))]
    if not all(isinstance(n.mean, Fingerprint) for n in nodes):
        return
    ax = plot_fingerprints([n.mean for n in nodes], [f"node {n.id} ({n.label})" for n in nodes],
                           title="mean fingerprints of the first nodes")
    save_figure(ax.figure, out / "fingerprints.png")


def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def report_markdown(report: dict) -> str:
    """The mission report in Markdown: Table 1 of paper 001 side by side with this run."""
    r = report
    table = (
        ("Fingerprints", PAPER_TABLE_1["fingerprints"], f"{r['samples']} samples"),
        ("Distance travelled", PAPER_TABLE_1["distance"], f"{r['distance_m']:.0f} m"),
        ("Scenarios", PAPER_TABLE_1["scenarios"], f"{r['scenarios_successful']}/{r['paths']}"),
        ("Kidnapping", PAPER_TABLE_1["kidnapping"],
         f"{r['kidnappings_recovered']}/{r['kidnappings']}"),
        ("Fingerprint Matching (GA)", PAPER_TABLE_1["ga"], _pct(r["ga_only_success"])),
        ("POMDP localization", PAPER_TABLE_1["pomdp"], _pct(r["localization_success"])),
        ("Loop closing", PAPER_TABLE_1["loops"],
         f"{r['loop_closures_detected']}/{r['loop_closures']} "
         f"({r['false_merges']} false merges)"),
    )
    lines = [
        f"# Topological SLAM mission: world `{r['world']}`, seed {r['seed']}"
        + (" (quick)" if r["quick"] else ""),
        "",
        "## Table 1 of paper 001, side by side",
        "",
        markdown_table(("", "paper (001, Table 1)", "this run"), table),
        "",
        "## The map",
        "",
        f"{r['nodes']} nodes and {r['edges']} edges from {r['exploration_samples']} fingerprints "
        f"over {r['exploration_m']:.0f} m of exploration (θ = {r['theta']:.2f}, calibrated on "
        f"the first 5 m; β = {r['sharpness']:.2f}, calibrated on the exploration's own map). "
        f"Ground truth: {r['rooms']} rooms, {r['rooms_visited']} visited (the others are behind "
        f"closed or half-open doors); {r['corridor_nodes']} nodes lie in corridors, crossings "
        "and halls.",
        "",
        markdown_table(("visited room", "nodes"),
                       tuple(r["nodes_per_visited_room"].items())),
        "",
        "![map](map.png)",
        "",
        "## Localization",
        "",
        f"{r['paths']} new paths, {r['samples']} fingerprints, {r['distance_m']:.0f} m, global "
        f"localization from a uniform belief on each; {r['kidnappings']} kidnappings. "
        f"Place model: `{r['place_model']}`. {_motion_text(r['config'])} A step "
        "succeeds when the most probable node is the robot's place: a node one of whose "
        "mapping readings lies within 0.75 m of the distance to the nearest mapping reading "
        "(the nearest node, the one across a place boundary, a node mapped twice over the "
        "same place). Success is counted from the first step whose entropy is under the "
        "confidence level (1 nat), without the 5 recovery steps after each kidnapping; a "
        "scenario succeeds when its path ends on a right node; a kidnapping is recovered when "
        "a right node is found again within 5 steps. With the nearest node only as the truth: "
        f"POMDP {_pct(r['localization_success_nearest'])}, GA alone "
        f"{_pct(r['ga_only_success_nearest'])}. "
        f"Mean step: {r['mean_step_ms']:.1f} ms (feature extraction, matching, belief update; "
        f"the simulator's rendering excluded). Map updates: {r['map_updates']}.",
        "",
        markdown_table(("path", "steps", "converged at", "success after convergence",
                        "GA only", "kidnappings recovered"),
                       tuple((k + 1, s["steps"], s["converged_at"],
                              _pct(s["correct"] / max(1, s["counted"])),
                              _pct(s["ga_correct"] / max(1, s["steps"])),
                              f"{sum(s['recovered'])}/{len(s['recovered'])}")
                             for k, s in enumerate(r["per_path"]))),
        "",
        "![belief](belief.png)",
        "",
        "![entropy](entropy.png)",
        "",
        "## POMDP, stability mode and route consistency",
        "",
        "The same drives (split at the kidnappings), evaluated at the places the route "
        "localizer detects; conditions after paper 004 (noise: 2° bearing jitter and 3 "
        "spurious features; occlusion: a random sector of the circle hidden). Success is "
        "strict (right when the estimate is the nearest mapped node); AEL is paper 003's "
        "accumulated error against that truth (lower is better).",
        "",
        markdown_table(
            ("condition", "POMDP", "stability (LTM)", "route consistency", "AEL POMDP",
             "AEL stability", "AEL route", "places"),
            tuple((name, _pct(c["pomdp"]["success"]), _maybe(c, "stability", "success"),
                   _pct(c["route"]["success"]), round(c["pomdp"]["ael"], 2),
                   _maybe(c, "stability", "ael"), round(c["route"]["ael"], 2),
                   c["pomdp"]["total"]) for name, c in r["comparison"].items())),
        "",
        *_route_markdown(r),
        "## Loop closing",
        "",
        f"{r['loop_closures']} revisits in the exploration (ground truth: the robot back "
        "within 1 m of a place passed more than 8 m of travel earlier, for at least 3 m); "
        f"{r['loop_closures_detected']} detected, {r['loops_closed']} loops closed, "
        f"{r['false_merges']} false merges (closed into a node whose readings lie more than "
        "2 m from the robot).",
        "",
        *(["![fingerprints](fingerprints.png)", ""] if r.get("fingerprints_png") else []),
        "## Timings",
        "",
        markdown_table(("stage", "seconds"),
                       tuple((k.removesuffix("_s"), v) for k, v in r["timings_s"].items())),
        "",
        "The whole configuration is in `config.toml` (`fpslam mission --config config.toml` "
        "repeats the run) and under `config` in report.json.",
        "",
    ]
    return "\n".join(lines)


def _maybe(comparison: dict, method: str, key: str) -> str:
    if method not in comparison:
        return "—"
    value = comparison[method][key]
    return _pct(value) if key == "success" else str(round(value, 2))


def _motion_text(config: dict) -> str:
    motion = config["slam"]["localizer"]["motion"]
    reset = config["slam"]["localizer"]["reset"]
    if motion["phases"] == 1 and not motion["directed"]:
        states = "The belief is over the nodes (one motion state per node, the thesis's)."
    else:
        states = (f"The belief is over {motion['phases']} phases of the stay in each node"
                  + (" and the neighbour it was entered from" if motion["directed"] else "")
                  + ", reported over the nodes.")
    if reset is None:
        return states + " No sensor resetting."
    return (states + f" Sensor resetting at {reset['threshold']:g} nats (mix "
            f"{reset['mix']:g}).")


def write_report(out: Path, report: dict, markdown: str) -> None:
    """report.json (the figures and the configuration) and report.md, written atomically."""
    atomic_write_text(out / "report.json", json.dumps(report, indent=1, default=json_value)
                      + "\n")
    atomic_write_text(out / "report.md", markdown)


def json_value(value):
    """numpy scalars and arrays as JSON values (``json.dumps(default=...)``)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def write_mission(out: Path, config, setup, explore, slam, topomap, loops, records, scores,
                  comparison, theta, beta, timings) -> dict:
    """Write the mission's report, configuration, map and pictures under ``out`` (created
    now); returns the report's JSON object."""
    report = summary(config, setup, explore, slam, topomap, loops, records, scores,
                     comparison, theta, beta, timings)
    out.mkdir(parents=True, exist_ok=True)
    save_map(topomap, out / "map.json")
    _figures(out, setup, explore, slam, topomap, records,
             config.slam.localizer.confident)
    atomic_write_text(out / "config.toml", config_to_toml(config))
    write_report(out, report, report_markdown(report))
    return report
