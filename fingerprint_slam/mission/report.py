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
from scipy.spatial import cKDTree

from fingerprint_slam.experiments.report import markdown_table, percent
from fingerprint_slam.fingerprint import Fingerprint
from fingerprint_slam.io.atomic import atomic_write_text
from fingerprint_slam.io.mapfile import save_map
from fingerprint_slam.mission.config import config_to_dict, config_to_toml
from fingerprint_slam.mission.evaluation import node_regions, strict_ceiling
from fingerprint_slam.mission.route_report import route_markdown, route_summary
from fingerprint_slam.plots import (
    plot_beliefs,
    plot_entropy,
    plot_fingerprints,
    plot_map,
    plot_node_regions,
    save_figure,
)

__all__ = ["PAPER_TABLE_1", "json_value", "node_owners", "per_region", "report_markdown",
           "summary", "write_mission", "write_report"]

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


def node_owners(topomap, labels, member_node) -> dict[int, str | None]:
    """Each node's region: the region label (from ``labels``, one per mapping reading)
    of more than half of its mapping readings (``member_node``: each reading's node id),
    None when no region holds a majority."""
    owners = {}
    member_node = np.asarray(member_node)
    for node in topomap.nodes:
        mine = [labels[k] for k in np.flatnonzero(member_node == node.id)]
        top = max(set(mine), key=mine.count, default=None) if mine else None
        owners[node.id] = top if top is not None and mine.count(top) * 2 > len(mine) else None
    return owners


def per_region(records, regions: list[str]) -> dict[str, dict]:
    """For each region of ``regions``: the counted localization steps taken in it and the
    strict (and lenient) success over them."""
    out = {}
    for name in regions:
        n = right = lenient = 0
        for rec in records:
            here = np.array([lab == name for lab in rec["drive"].labels]) & rec["counted"]
            steps = np.flatnonzero(here)
            n += len(steps)
            right += int((rec["best"][steps] == rec["truth"][steps]).sum())
            lenient += int(rec["places"][steps, rec["best"][steps]].sum())
        out[name] = {"steps": n, "success": right / n if n else None,
                     "success_lenient": lenient / n if n else None}
    return out


def _error_summary(scores) -> dict:
    keys = ("errors", "lag", "early", "neighbour", "lenient", "two_passes",
            "place_model_local")
    out = {k: int(sum(s["strict_errors"][k] for s in scores)) for k in keys}
    margins = np.array([m for s in scores for m in s["strict_errors"]["margin_m"]])
    margins = margins[np.isfinite(margins)]
    out["counted"] = int(sum(s["counted"] for s in scores))
    out["since_boundary"] = np.sum([s["strict_errors"]["since_boundary"] for s in scores],
                                   axis=0).tolist() if scores else [0, 0, 0, 0]
    out["margin_quartiles_m"] = ([round(float(q), 3) for q in np.quantile(margins,
                                                                       [0.25, 0.5, 0.75])]
                                 if margins.size else [])
    out["margin_under_0.5m"] = int((margins < 0.5).sum())
    return out


def _ceiling(config, topomap, records, member_xy, member_node) -> dict:
    """The strict success of oracle localizers with the position errors of
    ``config.evaluation.ceiling_sigmas_m`` over the counted steps (its own random stream,
    so that no other figure changes), the median distance (m) of those steps to the
    nearest mapping reading and how many of them enter another node's region than the
    step before's."""
    sigmas = tuple(config.evaluation.ceiling_sigmas_m)
    xy = np.concatenate([rec["drive"].true_poses[rec["counted"], :2] for rec in records]
                        or [np.zeros((0, 2))])
    success = strict_ceiling(topomap, member_xy, member_node, xy, sigmas,
                             np.random.default_rng([config.seed, 2]))
    near = cKDTree(np.asarray(member_xy, dtype=float)).query(xy)[0] if len(xy) else [np.nan]
    changes = sum(int((rec["counted"][1:] & (np.diff(rec["truth"]) != 0)).sum())
                  for rec in records)
    return {"sigma_m": list(sigmas), "success": success,
            "nearest_reading_median_m": round(float(np.median(near)), 3),
            "truth_changes": changes}


def _calibrated_text(beta: float, reference: float | None) -> str:
    if reference is None:
        return f"β = {beta:.2f}, calibrated on the exploration's own map"
    return (f"β = {beta:.2f} and loop closing's reference score r = {reference:.2f}, both "
            "calibrated on the exploration's own map; a revisit scores under r as often as "
            "the best node elsewhere scores over it")


def summary(config, setup, explore, slam, topomap, loops, records, scores, comparison,
            theta, beta, timings, member_xy=None, member_node=None, *,
            reference: float | None = None) -> dict:
    """The report's JSON object (see :func:`report_markdown` for what each figure means).

    The success figures without a suffix are strict (the most probable node is the node
    whose region, from the mapping readings, holds the robot); ``_lenient`` the lenient
    ones (any node with a mapping reading within the truth tolerance of the nearest)."""
    member_node = slam.assignment if member_node is None else member_node
    member_xy = explore.true_poses[:, :2] if member_xy is None else member_xy
    kinds = {r.id: r.kind for r in setup.world.regions}
    rooms = sorted(r for r, k in kinds.items() if k == "room")
    owners = node_owners(topomap, explore.labels, member_node)
    owned = list(owners.values())
    visited_rooms = sorted({lab for lab in owned if lab in rooms})
    steps = sum(s["steps"] for s in scores)
    counted = max(1, sum(s["counted"] for s in scores))
    ms = np.concatenate([rec["ms"] + rec["drive"].extract_ms for rec in records])
    recovered = [r for s in scores for r in s["recovered"]]
    recovered_lenient = [r for s in scores for r in s["recovered_lenient"]]
    room_success = per_region(records, rooms)
    leaves = sum(1 for d in setup.world.doors if d.state != "none")
    scores_out = [{k: v for k, v in s.items() if k != "strict_errors"}
                  | {"strict_errors": {k: v for k, v in s["strict_errors"].items()
                                       if k != "margin_m"}} for s in scores]
    return {
        "world": setup.world.name,
        "seed": config.seed,
        "quick": config.quick,
        "nodes": len(topomap),
        "edges": len(topomap.edges),
        "rooms": len(rooms),
        "rooms_visited": len(visited_rooms),
        "nodes_per_room": {r: owned.count(r) for r in rooms},
        "rooms_recognised": sum(1 for r in visited_rooms if room_success[r]["steps"]
                                and room_success[r]["success"] > 0.5),
        "per_room": room_success,
        "corridor_nodes": sum(1 for lab in owned if lab is not None and kinds.get(lab) in
                              ("corridor", "crossing", "hallway", "outdoor")),
        "exploration_m": round(float(explore.travelled[-1]), 2),
        "exploration_samples": len(explore),
        "exploration_doors": config.exploration.doors,
        "paths": len(records),
        "samples": steps,
        "distance_m": round(float(sum(rec["drive"].travelled[-1] for rec in records)), 2),
        "localization_success": sum(s["correct"] for s in scores) / counted,
        "localization_success_lenient": sum(s["correct_lenient"] for s in scores) / counted,
        "ga_only_success": sum(s["ga_correct"] for s in scores) / max(1, steps),
        "ga_only_success_lenient": sum(s["ga_correct_lenient"] for s in scores) / max(1, steps),
        "strict_errors": _error_summary(scores),
        "strict_ceiling": _ceiling(config, topomap, records, member_xy, member_node),
        "scenarios_successful": sum(1 for s in scores if s["converged_at"] < s["steps"]
                                    and s["final_correct"]),
        "kidnappings": len(recovered),
        "kidnappings_recovered": int(sum(recovered)),
        "kidnappings_recovered_lenient": int(sum(recovered_lenient)),
        "doors_with_leaf": leaves,
        "doors_changed_share": (float(np.mean([len(s["doors_changed"]) / leaves
                                               for s in scores])) if leaves and scores
                                else 0.0),
        "loop_closures": len(loops["episodes"]),
        "loop_closures_detected": int(sum(loops["detected"])),
        "loop_closures_followed": int(sum(h == "followed" for h in loops["detected_by"])),
        "loops_closed": len(loops["events"]),
        "false_merges": len(loops["false"]),
        "mean_step_ms": float(ms.mean()),
        "map_updates": int(sum(s["updates"] for s in scores)),
        "theta": theta,
        "sharpness": beta,
        "reference_score": reference,
        "per_path": scores_out,
        "loops": loops,
        "comparison": comparison,
        **route_summary(comparison),
        "timings_s": {k: round(v, 1) for k, v in timings.items()},
        "fingerprints_png": all(isinstance(n.mean, Fingerprint) for n in topomap.nodes),
        "place_model": repr(setup.model),
        "config": config_to_dict(config),
    }


def _figures(out: Path, setup, explore, slam, topomap, records, confident: float,
             member_xy, member_node) -> None:
    """map.png, node-regions.png, belief.png, entropy.png and, for fingerprints,
    fingerprints.png."""
    ax = plot_map(topomap, setup.geometry, path=explore.true_poses)
    save_figure(ax.figure, out / "map.png")
    space = setup.space
    rows, cols = np.nonzero(space.label >= 0)
    region = np.full(space.shape, -1, dtype=np.int64)
    region[rows, cols] = node_regions(topomap, member_xy, member_node, space.xy(rows, cols))
    h = 0.5 * space.resolution
    extent = (space.x0 - h, space.x0 + space.shape[1] * space.resolution - h,
              space.y0 - h, space.y0 + space.shape[0] * space.resolution - h)
    ax = plot_node_regions(region, extent, setup.geometry, readings=np.asarray(member_xy),
                           names=[str(n.id) for n in topomap.nodes],
                           title=f"{len(topomap)} node regions (the strict truth): the node of "
                                 "the nearest mapping reading")
    save_figure(ax.figure, out / "node-regions.png")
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


def report_markdown(report: dict) -> str:
    """The mission report in Markdown: Table 1 of paper 001 side by side with this run."""
    r = report
    table = (
        ("Fingerprints", PAPER_TABLE_1["fingerprints"], f"{r['samples']} samples"),
        ("Distance travelled", PAPER_TABLE_1["distance"], f"{r['distance_m']:.0f} m"),
        ("Scenarios", PAPER_TABLE_1["scenarios"], f"{r['scenarios_successful']}/{r['paths']}"),
        ("Kidnapping", PAPER_TABLE_1["kidnapping"],
         f"{r['kidnappings_recovered']}/{r['kidnappings']}"),
        ("Fingerprint Matching (GA)", PAPER_TABLE_1["ga"],
         f"{percent(r['ga_only_success'])} (lenient {percent(r['ga_only_success_lenient'])})"),
        ("POMDP localization", PAPER_TABLE_1["pomdp"],
         f"{percent(r['localization_success'])} (lenient "
         f"{percent(r['localization_success_lenient'])})"),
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
        f"the first 5 m; {_calibrated_text(r['sharpness'], r.get('reference_score'))}), "
        f"explored with the doors {_doors_text(r['exploration_doors'])}. Ground truth: "
        f"{r['rooms']} rooms, {r['rooms_visited']} with a node of their own (a node most of "
        f"whose mapping readings lie in the room); {r['corridor_nodes']} nodes lie in "
        "corridors, crossings and halls.",
        "",
        "![map](map.png)",
        "",
        "The truth of every figure below is defined once, from the mapping readings: the "
        "robot is in the node of the mapping reading nearest to it (the node's region: the "
        "positions nearer to one of its readings than to any other node's).",
        "",
        "![node regions](node-regions.png)",
        "",
        "## Localization",
        "",
        f"{r['paths']} new paths, {r['samples']} fingerprints, {r['distance_m']:.0f} m, global "
        f"localization from a uniform belief on each; {r['kidnappings']} kidnappings. "
        f"Place model: `{r['place_model']}`. {_motion_text(r['config'])} A step "
        "succeeds (strictly) when the most probable node is the node whose region holds the "
        "robot. Success is counted from the first step whose entropy is under the "
        "confidence level (1 nat), without the 5 recovery steps after each kidnapping; a "
        "scenario succeeds when its path ends on the true node; a kidnapping is recovered "
        "when the true node is found again within 5 steps "
        f"({r['kidnappings_recovered_lenient']}/{r['kidnappings']} leniently). Lenient "
        "figures, beside the strict ones: a node is right when one of its mapping readings "
        f"lies within {r['config']['evaluation']['truth_tolerance_m']:g} m of the distance "
        "to the nearest mapping reading (the node across a place boundary, a node mapped "
        "twice over the same place): POMDP "
        f"{percent(r['localization_success_lenient'])}, GA alone "
        f"{percent(r['ga_only_success_lenient'])}. On each path "
        f"{percent(r['doors_changed_share'])} of the {r['doors_with_leaf']} doors with a leaf "
        "were in another state than while mapping (never a door the path passes). "
        f"Mean step: {r['mean_step_ms']:.1f} ms (feature extraction, matching, belief update; "
        f"the simulator's rendering excluded). Map updates: {r['map_updates']}.",
        "",
        markdown_table(("path", "steps", "converged at", "success after convergence",
                        "lenient", "GA only", "kidnappings recovered", "doors changed"),
                       tuple((k + 1, s["steps"], s["converged_at"],
                              percent(s["correct"] / max(1, s["counted"])),
                              percent(s["correct_lenient"] / max(1, s["counted"])),
                              percent(s["ga_correct"] / max(1, s["steps"])),
                              f"{sum(s['recovered'])}/{len(s['recovered'])}",
                              ", ".join(f"{d} {v}" for d, v in s["doors_changed"].items())
                              or "—")
                             for k, s in enumerate(r["per_path"]))),
        "",
        *_errors_text(r["strict_errors"]),
        *_ceiling_text(r["strict_ceiling"], r["localization_success"]),
        "Per room (the counted steps taken in the room; nodes: those most of whose mapping "
        f"readings lie in it); {r['rooms_recognised']} of {r['rooms']} rooms have a node "
        "of their own and most of their counted steps strictly right:",
        "",
        markdown_table(("room", "nodes", "steps", "success", "lenient"),
                       tuple((name, r["nodes_per_room"][name], v["steps"],
                              "—" if v["success"] is None else percent(v["success"]),
                              "—" if v["success_lenient"] is None
                              else percent(v["success_lenient"]))
                             for name, v in r["per_room"].items())),
        "",
        "![belief](belief.png)",
        "",
        "![entropy](entropy.png)",
        "",
        "## POMDP, stability mode and route consistency",
        "",
        "The same drives (split at the kidnappings), evaluated at the places the route "
        "localizer detects; conditions after paper 004 (noise: 2° bearing jitter and 3 "
        "spurious features; occlusion: a random sector of the circle hidden). AEL is paper "
        "003's accumulated error (lower is better). Success is strict, the lenient figure "
        "in brackets.",
        "",
        markdown_table(
            ("condition", "POMDP", "stability (LTM)", "route consistency", "AEL POMDP",
             "AEL stability", "AEL route", "places"),
            tuple((name, _both(c["pomdp"]), _maybe(c, "stability", "success"),
                   _both(c["route"]), round(c["pomdp"]["ael"], 2),
                   _maybe(c, "stability", "ael"), round(c["route"]["ael"], 2),
                   c["pomdp"]["total"]) for name, c in r["comparison"].items())),
        "",
        *route_markdown(r),
        "## Loop closing",
        "",
        f"{r['loop_closures']} revisits in the exploration (ground truth: the robot back "
        "within 1 m of a place passed more than 8 m of travel earlier, for at least 3 m); "
        f"{r['loop_closures_detected']} detected ({r.get('loop_closures_followed', 0)} of "
        "them without a loop closed during the revisit: the robot followed the map through "
        "all of it, on nodes with readings within 2 m, after a loop closed just before), "
        f"{r['loops_closed']} loops closed, {r['false_merges']} false merges (closed into a "
        "node whose readings lie more than 2 m from the robot; a false merge detects "
        "nothing).",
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


def _both(method: dict) -> str:
    return f"{percent(method['success'])} ({percent(method['success_lenient'])})"


def _maybe(comparison: dict, method: str, key: str) -> str:
    if method not in comparison:
        return "—"
    value = comparison[method][key]
    return _both(comparison[method]) if key == "success" else str(round(value, 2))


def _doors_text(doors: str) -> str:
    return "open" if doors == "open" else "as the world file has them"


def _errors_text(e: dict) -> list[str]:
    """Where the strict errors come from (see
    :func:`~fingerprint_slam.mission.evaluation.strict_error_causes`)."""
    if not e["errors"]:
        return ["No strict error among the counted steps.", ""]
    q = e["margin_quartiles_m"]
    return [f"Strict errors: {e['errors']} of {e['counted']} counted steps. Of them "
            f"{e['lag']} name the true node of one of the 3 steps before (the belief lags "
            f"behind a node boundary), {e['early']} that of one of the 3 steps after, "
            f"{e['neighbour']} a neighbour of the true node, {e['lenient']} a node right by "
            f"the lenient truth; {', '.join(map(str, e['since_boundary'][:3]))} come 0, 1, 2 "
            f"steps and {e['since_boundary'][3]} 3 or more after the true node changed along "
            f"the path; {e['margin_under_0.5m']} are within 0.5 m of the true "
            "node's region (robot to the chosen node's nearest mapping reading, minus to the "
            f"nearest; quartiles {', '.join(f'{v:.2f}' for v in q)} m), and of these "
            f"{e['two_passes']} name a node whose reading there was taken on another pass "
            "of the exploration (more than 5 m of travel apart from the nearest: the map "
            "holds the place twice, its revisit's readings in other nodes). The place model "
            "alone, choosing only between the true node and its map neighbours, is right at "
            f"{e['place_model_local']} of the {e['counted']} counted steps "
            f"({percent(e['place_model_local'] / e['counted'])}): the observation's own "
            "resolution at a node boundary, which a filter that follows its readings there "
            "does not exceed by much.", ""]


def _ceiling_text(c: dict, success: float) -> list[str]:
    """What the strict truth leaves a localizer of a given accuracy (:func:`_ceiling`)."""
    if not c["sigma_m"]:
        return []
    return ["The ceiling of the strict truth: a localizer that knew the robot's true "
            "position to within an isotropic Gaussian error of "
            f"{' / '.join(f'{100 * s:g}' for s in c['sigma_m'])} cm, naming the node whose "
            "region holds it, would be strictly right at "
            f"{' / '.join(percent(v) for v in c['success'])} of the counted steps (the "
            f"POMDP: {percent(success)}). A counted step lies a median "
            f"{100 * c['nearest_reading_median_m']:.1f} cm from the nearest mapping reading, "
            f"and {c['truth_changes']} of them enter another node's region than the step "
            "before's: the paths retrace the mapping drive, across the boundaries between "
            "nodes mapped in turn and between nodes mapped on two passes.", ""]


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
                  comparison, theta, beta, timings, member_xy=None, member_node=None, *,
                  reference: float | None = None) -> dict:
    """Write the mission's report, configuration, map and pictures under ``out`` (created
    now); returns the report's JSON object.  ``member_xy`` (M, 2) and ``member_node``
    (M,) are the mapping readings' true positions and node ids (default: the
    exploration's and the mapping's assignment)."""
    member_xy = explore.true_poses[:, :2] if member_xy is None else member_xy
    member_node = slam.assignment if member_node is None else member_node
    report = summary(config, setup, explore, slam, topomap, loops, records, scores,
                     comparison, theta, beta, timings, member_xy, member_node,
                     reference=reference)
    out.mkdir(parents=True, exist_ok=True)
    save_map(topomap, out / "map.json")
    _figures(out, setup, explore, slam, topomap, records,
             config.slam.localizer.confident, member_xy, member_node)
    atomic_write_text(out / "config.toml", config_to_toml(config))
    write_report(out, report, report_markdown(report))
    return report
