"""The localizer comparison (papers 003, 004): its figures do not depend on the workers."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import bayesprog as bp
from bayesprog.errors import DomainError
from fingerprint_slam.mission.compare import _diagnose, compare_localizers
from fingerprint_slam.mission.config import PlaceConfig
from fingerprint_slam.sim.drive import Drive
from fingerprint_slam.slam.localizer import LocalizerConfig
from fingerprint_slam.slam.mapping import MappingConfig
from fingerprint_slam.slam.route import ObservedNode, RouteConfig, RouteEvidence, map_moves
from fingerprint_slam.slam.route_fit import RouteFitConfig

from ..slam.factories import chain_map, noisy_copy


def _setup():
    rng = np.random.default_rng(11)
    topomap = chain_map(rng, n=5, members=3, spacing=1.0)
    # members 0.25 m apart along each node, the drives along the chain and back
    member_xy = np.array([[k * 1.0 + (j - 1) * 0.25, 0.0] for k in range(5) for j in range(3)])
    member_node = np.repeat(np.arange(5), 3)
    parts = []
    for order in (range(5), range(4, -1, -1)):
        nodes = [k for k in order for _ in range(4)]
        x = np.array([k * 1.0 + (j - 1.5) * 0.2 for k in order for j in range(4)])
        poses = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
        descriptors = tuple(noisy_copy(topomap.nodes[k].mean, rng) for k in nodes)
        parts.append(Drive(poses, poses.copy(), (None,) * len(nodes), descriptors))
    return topomap, parts, member_xy, member_node


def _compare(workers: int) -> dict:
    topomap, parts, member_xy, member_node = _setup()
    model = PlaceConfig("fingerprint").build()
    return compare_localizers(topomap, parts, model, LocalizerConfig(), MappingConfig(theta=0.5),
                              member_xy, member_node, np.random.default_rng(3),
                              fit=RouteFitConfig(enabled=False), workers=workers)


@pytest.fixture(scope="module")
def alone() -> dict:
    return _compare(1)


def test_the_comparison_is_the_same_in_worker_processes(alone):
    assert set(alone) == {"original", "noise", "noise + 25% occlusion",
                          "noise + 50% occlusion"}
    assert alone["original"]["pomdp"]["total"] == alone["original"]["route"]["total"] > 0
    # the conditions see different views, drawn in a fixed order before any worker starts
    assert len({repr(alone[c]) for c in alone}) > 1
    assert _compare(2) == alone


def _in_a_daemon(queue, x64: bool):
    bp.enable_x64(x64)  # the parent's precision, as the comparison's own workers take it
    queue.put(_compare(2))


def test_a_daemonic_worker_compares_in_itself(alone):
    # a sweep's dask worker is daemonic and may not start processes of its own
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    process = context.Process(target=_in_a_daemon,
                              args=(queue, bool(jax.config.jax_enable_x64)), daemon=True)
    process.start()
    result = queue.get(timeout=120)
    process.join(timeout=60)
    assert process.exitcode == 0
    assert result == alone


def test_workers_must_be_a_positive_integer():
    with pytest.raises(DomainError, match="workers"):
        _compare(0)


def test_route_aels_split_by_whether_the_true_route_is_whole(alone):
    route = alone["original"]["route"]
    d = route["diagnosis"]
    for k in ("first", "second", "third"):
        assert route["ael_by_order"][k] == pytest.approx(
            d["ael_by_order_true_route_whole"][k] + d["ael_by_order_true_route_broken"][k])
    assert d["true_route_broken"]["first"] <= d["true_route_broken"]["third"] <= d["edges"]


def test_route_success_by_order_holds_the_configured_orders_success(alone):
    route = alone["original"]["route"]
    assert set(route["success_by_order"]) == {"first", "second", "third"}
    assert route["success_by_order"]["third"] == route["success"]  # the default order, 3
    assert all(0 <= v <= 1 for v in route["success_by_order"].values())


def test_route_errors_by_order_are_the_aels_positive_terms(alone):
    route = alone["original"]["route"]
    for k in ("first", "second", "third"):
        errors = route["errors_by_order"][k]
        # an error is an edge whose true node another node outweighs: never a success
        assert errors <= round(route["total"] * (1 - route["success_by_order"][k]))
        assert (errors == 0) == (route["ael_by_order"][k] == 0)
        # each term is at most 1
        assert route["ael_by_order"][k] <= errors + 1e-12


def test_a_move_beyond_reach_breaks_every_window_that_holds_it():
    topomap = chain_map(np.random.default_rng(0), n=5)
    moves = map_moves(topomap, 1)
    truth = np.array([0, 1, 2, 4, 4, 3])  # 2 -> 4 skips node 3
    nodes = tuple(ObservedNode(i, i + 1, i, 2.0 * i, 0.0) for i in range(len(truth)))
    evidence = RouteEvidence(nodes, np.eye(5)[truth], ("corridor",) * 6, ("corridor",) * 5,
                             moves, np.full(5, 2.0), np.zeros(4))
    counts = {"edges": 0, "true_move_not_in_map": 0, "true_turn_rejected": 0, "turns": 0,
              "places": 0, "place_model_first": 0,
              "true_route_broken": {"first": 0, "second": 0, "third": 0}}
    whole = _diagnose(counts, evidence, truth, RouteConfig(reach=1))
    assert counts["true_move_not_in_map"] == 1
    # windows ending at edges 2 (first), 2-3 (second), 2-4 (third) hold the skip
    assert counts["true_route_broken"] == {"first": 1, "second": 2, "third": 3}
    np.testing.assert_array_equal(whole, [True, True, False, False, False])
    assert counts["place_model_first"] == 6 and counts["turns"] == 2
    assert counts["true_turn_rejected"] == 0
