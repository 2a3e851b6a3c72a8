"""The host path of a single filter step against dense numpy and the compiled step."""

from __future__ import annotations

import numpy as np
import pytest

from bayesprog import BayesFilter, ZeroEvidenceError
from bayesprog.filtering import condition_on_host, joint_step
from bayesprog.observations import TableObservation
from bayesprog.transitions import DenseTransition, SparseTransition


def _random_sparse(rng, n, actions, slots):
    edges = []
    for _ in range(actions):
        src = np.repeat(np.arange(n), 3)
        dst = rng.integers(n, size=src.size)
        dst[:12] = 0  # node 0 gets more in-edges than the slots: a COO remainder
        edges.append((src, dst, rng.uniform(0.1, 1.0, src.size)))
    return SparseTransition.from_edges(n, edges, slots=slots)


@pytest.mark.parametrize("slots", [2, 5])
def test_sparse_host_step_equals_dense_numpy_and_the_compiled_step(slots: int) -> None:
    rng = np.random.default_rng(0)
    n, actions, outcomes = 40, 2, 3
    transition = _random_sparse(rng, n, actions, slots)
    table = rng.uniform(0.0, 1.0, (actions, n, outcomes))
    f = BayesFilter(transition, TableObservation.from_array(table))
    assert f._host is not None
    dense = transition.to_dense()
    b = rng.dirichlet(np.ones(n))
    for a in range(actions):
        for o in range(outcomes):
            expected = (b @ dense[a]) * table[a, :, o]
            np.testing.assert_allclose(f.step(b, action=a, observation=o),
                                       expected / expected.sum(), rtol=1e-12)
            joint, _ = joint_step(f.transition, f.observation, b, np.int32(a),
                                   np.int32(o), None, predict=True, observe=True)
            compiled, _ = condition_on_host(np.asarray(joint), b)
            np.testing.assert_allclose(f.step(b, action=a, observation=o), compiled,
                                       rtol=1e-12)
        predicted = b @ dense[a]
        np.testing.assert_allclose(f.step(b, action=a), predicted / predicted.sum(),
                                   rtol=1e-12)


def test_dense_host_step_and_zero_evidence() -> None:
    T = np.array([[[0.9, 0.1], [0.0, 1.0]]])
    O = np.array([[[1.0, 0.0], [0.0, 1.0]]])
    f = BayesFilter(DenseTransition.from_array(T), TableObservation.from_array(O))
    np.testing.assert_allclose(f.step(np.array([1.0, 0.0]), action=0, observation=1), [0, 1])
    with pytest.raises(ZeroEvidenceError, match="observation"):
        f.step(np.array([0.0, 1.0]), action=0, observation=0)
