"""The route-consistency section of the mission report (paper 003): its figures in
report.json and its markdown, beside the POMDP's at the same observed places."""

from __future__ import annotations

from fingerprint_slam.experiments.report import markdown_table, percent

__all__ = ["route_markdown", "route_summary"]


def route_summary(comparison: dict) -> dict:
    """The route-consistency figures of the original condition: ``route_success`` (strict)
    beside ``route_pomdp_success`` (the POMDP's, same drives and places), the lenient ones,
    ``route_ael_by_order`` (first, second, third order: W'_1, W'_12, W'_123, paper 003's
    Fig. 11), ``route_success_by_order`` (strict, the same orders),
    ``route_errors_by_order`` (the edges whose real weight falls short of another
    state's: AEL's terms, whose mean is AEL / errors), the same AEL without
    the continuity modification (W_1, W_12, W_123) and ``route_fit`` (the hyperparameters
    fitted on the validation path)."""
    c = comparison["original"]
    return {
        "route_success": c["route"]["success"],
        "route_pomdp_success": c["pomdp"]["success"],
        "route_success_lenient": c["route"]["success_lenient"],
        "route_pomdp_success_lenient": c["pomdp"]["success_lenient"],
        "route_places": c["route"]["total"],
        "route_ael_by_order": dict(c["route"]["ael_by_order"]),
        "route_success_by_order": dict(c["route"]["success_by_order"]),
        "route_errors_by_order": dict(c["route"]["errors_by_order"]),
        "route_ael_by_order_no_continuity": dict(c["route"]["ael_by_order_no_continuity"]),
        "route_fit": dict(c["route"]["fit"]),
        "route_diagnosis": dict(c["route"]["diagnosis"]),
    }


def route_markdown(r: dict) -> list[str]:
    """The report's route-consistency section from the figures of :func:`route_summary`."""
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
        f"Strict success {percent(r['route_success'])} against the POMDP's "
        f"{percent(r['route_pomdp_success'])} at the same {r['route_places']} observed places "
        f"(lenient: {percent(r['route_success_lenient'])} and "
        f"{percent(r['route_pomdp_success_lenient'])}); order {fit['order']}, α = "
        f"{fit['alpha']:g}, moves of up to {fit.get('reach', 1)} map edges, γ₁ = "
        f"{fit['gamma']:g}, γ₂ = {fit['gamma_objects']:g}, "
        f"K₁ = {fit['k1']:g}, K₂ = {fit['k2']:g}, {fitted}.",
        "",
        markdown_table(("", "W'_1", "W'_12", "W'_123"),
                       (("AEL, W' (this run)", round(ael["first"], 2), round(ael["second"], 2),
                         round(ael["third"], 2)),
                        ("AEL, W without continuity (this run)",
                         *(round(r["route_ael_by_order_no_continuity"][k], 2)
                           for k in ("first", "second", "third"))),
                        ("AEL (paper 003, test sequence 1)", 0.90, 0.37, 0.32),
                        ("strict success, W' (this run)",
                         *(percent(r["route_success_by_order"][k])
                           for k in ("first", "second", "third"))),
                        *_error_rows(r))),
        "",
        "Where the route model cannot follow the truth: of the "
        f"{d['edges']} observed edges, {d['true_move_not_in_map']} join true nodes more than "
        f"{fit.get('reach', 1)} map edges apart (the drive's segmentation into places does "
        "not match the map's nodes, or the map holds a place twice on paths far apart in "
        "its graph: no route of the map is the real one); of "
        f"{d['turns']} true routes of two moves, the encoders' turn rejects "
        f"{d['true_turn_rejected']}; the place model ranks the true node first at "
        f"{d['place_model_first']} of {d['places']} observed places. The POMDP uses "
        "every reading and its motion model; the route model one match per observed place "
        "(its readings averaged) and nothing of the readings between places.",
        "",
        *_route_breaks(d),
    ]


def _error_rows(r: dict) -> list[tuple]:
    """The AEL table's rows of its terms: the edges in error (w_norm < 1) and their mean
    shortfall 1 − w_norm.  A route's weight is a product over its k edges, so the real
    route of an error falls further short with the order even where errors become fewer."""
    errors = r["route_errors_by_order"]
    orders = ("first", "second", "third")
    ael = r["route_ael_by_order"]
    return [("edges in error, w_norm < 1 (this run)", *(errors[k] for k in orders)),
            ("mean shortfall 1 − w_norm of an error (this run)",
             *(round(ael[k] / errors[k], 3) if errors[k] else "—" for k in orders))]


def _route_breaks(d: dict) -> list[str]:
    """The AEL per order split by whether the true route of the last 3 edges is a route of
    the model: where it is not (a move beyond reach, a turn rejected), its weight is 0
    for every window that holds the break, and longer windows hold more breaks."""
    if "true_route_broken" not in d:
        return []
    broken, whole = d["ael_by_order_true_route_broken"], d["ael_by_order_true_route_whole"]
    orders = ("first", "second", "third")
    return [
        "The true route of the last 1, 2, 3 observed edges is no route of the model (weight "
        "0) at " + ", ".join(str(d["true_route_broken"][k]) for k in orders)
        + f" of the {d['edges']} edges. AEL per order over the "
        f"{d['edges'] - d['true_route_broken']['third']} edges whose true route of 3 edges "
        "is whole and over the others:",
        "",
        markdown_table(("", "W'_1", "W'_12", "W'_123"),
                       (("AEL, true route of 3 edges whole", *(round(whole[k], 2)
                                                                for k in orders)),
                        ("AEL, true route broken", *(round(broken[k], 2) for k in orders)))),
        "",
    ]
