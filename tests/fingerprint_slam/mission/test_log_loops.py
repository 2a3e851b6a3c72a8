"""All-vs-all loop closure on a log: the odometric heading and position gates on a scripted
place model (the matches are given, so the detection rule alone is under test)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from bayesprog.errors import DomainError
from fingerprint_slam.mission.log_eval import (
    LogConfig,
    heading_consistent,
    loop_closure_scores,
    position_consistent,
)
from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.drive import Drive


def _square_laps(laps: int = 2, side: int = 20, step: float = 0.5) -> np.ndarray:
    """Poses every ``step`` metres around a square of ``side`` steps, counter-clockwise,
    facing the way of travel (side 0 east, side 1 north, ...)."""
    poses = []
    for _ in range(laps):
        x, y = 0.0, 0.0
        for k in range(4):
            heading = k * math.pi / 2
            for _ in range(side):
                poses.append((x, y, heading))
                x, y = x + step * math.cos(heading), y + step * math.sin(heading)
    return np.array(poses)


class _ScriptedMatches:
    """A place model whose verified matches are scripted per query reading: ``script[t]``
    the (reading, score, pose of the reading in t's frame) candidates, best first."""

    def __init__(self, script: dict[int, list[tuple[int, float, np.ndarray]]]):
        self.script = script

    def views(self, topomap, exemplars):
        return None

    def matches(self, views, descriptor, allowed):
        return [m for m in self.script.get(descriptor, []) if allowed[m[0]]]


def _drive(poses: np.ndarray) -> Drive:
    return Drive(poses, poses, (None,) * len(poses), tuple(range(len(poses))), (),
                 np.zeros(len(poses)))


def test_a_match_turned_against_the_odometry_is_not_a_detection():
    poses = _square_laps()
    d = _drive(poses)
    query = 80 + 5  # second lap, first side, facing east
    # reading 25 faces north (the second side), reading 5 is the query's own place: each
    # scripted as "the query stands where this reading stands", so both resolve to
    # themselves; 25's match claims a heading 90° from the odometry's
    script = {query: [(25, -1.0, np.zeros(3)), (5, -2.0, np.zeros(3))]}
    model = _ScriptedMatches(script)
    gated = loop_closure_scores(model, d, LogConfig())
    assert gated.best[query] == 5 and gated.score[query] == -2.0
    assert gated.appearance_best[query] == 25 and gated.appearance_score[query] == -1.0
    others = np.delete(np.arange(len(d)), query)
    assert np.all(gated.best[others] == -1) and np.all(np.isneginf(gated.score[others]))
    # no gate: the best match, as by appearance
    open_ = loop_closure_scores(model, d, replace(LogConfig(), heading_gate=None,
                                                  position_gate=None))
    assert open_.best[query] == open_.appearance_best[query] == 25
    # odometry so poor that 40 m of travel may turn the heading by radians: 25 passes
    loose = replace(LogConfig(), odometry=Odometry(k_right=0.05, k_left=0.05))
    assert loop_closure_scores(model, d, loose).best[query] == 25


def test_the_heading_gate_widens_with_the_travel_between_the_readings():
    config = LogConfig()
    odometry = np.zeros((3, 3))
    pose = np.array([0.0, 0.0, math.radians(-20.0)])  # claims the query turned by +20°
    # σ² = floor² + |V_t − V_j|: 20° is 10 floors (2°) without drift, 1.3 σ with 0.07 rad²
    assert not heading_consistent(pose, 2, 0, odometry, np.array([0.0, 0.0, 0.0]), config)
    assert heading_consistent(pose, 2, 0, odometry, np.array([0.0, 0.0, 0.07]), config)
    # the odometry turned by the same 20°: consistent without drift
    odometry[2, 2] = math.radians(20.0)
    assert heading_consistent(pose, 2, 0, odometry, np.zeros(3), config)
    # a wrapped difference: odometry at +179°, the match claims −179° (2° apart)
    odometry[2, 2] = math.radians(179.0)
    assert heading_consistent(np.array([0.0, 0.0, math.radians(179.0)]), 2, 0, odometry,
                              np.full(3, 1e-3), config)
    assert heading_consistent(pose, 2, 0, odometry, np.zeros(3),
                              replace(config, heading_gate=None))


def test_a_match_placed_off_the_odometry_is_not_a_detection():
    """Readings 0.5 m apart on a straight line: the match's position of the query (reading
    t) in reading j's frame against the odometry's, with Mahalanobis distance
    |e| / sqrt(Σ + floor²)."""
    config = LogConfig()  # gate 3.44, floor 0.3 m
    odometry = np.column_stack([np.linspace(0.0, 40.0, 81), np.zeros(81), np.zeros(81)])

    def claim(t, j, lateral):  # j's pose in t's frame when t lies `lateral` m to the left
        return np.array([odometry[j, 0] - odometry[t, 0], -lateral, 0.0])

    exact = Odometry(k_right=0.0, k_left=0.0).dead_reckoning(odometry)
    assert position_consistent(claim(80, 78, 1.0), 80, 78, odometry, exact, config)  # 3.33
    assert not position_consistent(claim(80, 78, 1.1), 80, 78, odometry, exact, config)
    # eq. 2.2's drift over 40 m: lateral σ² ≈ (k_R + k_L) / d² · L³ / 3 = 3.4 m²
    noisy = Odometry().dead_reckoning(odometry)
    assert position_consistent(claim(80, 0, 3.0), 80, 0, odometry, noisy, config)
    assert not position_consistent(claim(80, 78, 3.0), 80, 78, odometry, noisy, config)
    assert position_consistent(claim(80, 78, 3.0), 80, 78, odometry, exact,
                               replace(config, position_gate=None))


@pytest.mark.parametrize("field, value", [("heading_gate", 0.0), ("heading_gate", -1.0),
                                          ("heading_floor_deg", 0.0), ("position_gate", 0.0),
                                          ("position_floor_m", -0.1)])
def test_bad_heading_gate_settings_are_named(field, value):
    with pytest.raises(DomainError, match=field):
        LogConfig(**{field: value})
