"""A long filter run under a progress bar: chunked scans give the same answers."""

from __future__ import annotations

import numpy as np
import pytest

from bayesprog import BayesFilter, ZeroEvidenceError, read_pomdp
from tests.conftest import shared_path


def _simulate(pomdp, rng, steps):
    s = rng.choice(pomdp.num_states, p=pomdp.start)
    actions, observations = [], []
    for _ in range(steps):
        a = int(rng.integers(pomdp.num_actions))
        s = rng.choice(pomdp.num_states, p=pomdp.T[a, s])
        actions.append(a)
        observations.append(int(rng.choice(pomdp.num_observations, p=pomdp.O[a, s])))
    return actions, observations


def test_chunked_run_equals_one_scan_and_names_the_global_step() -> None:
    pomdp = read_pomdp(shared_path("pomdp/hallway2.pomdp"))
    f = BayesFilter.from_pomdp(pomdp)
    actions, observations = _simulate(pomdp, np.random.default_rng(3), 700)
    whole = f.run(actions, observations)
    chunked = f.run(actions, observations, progress=True, chunk=256)
    np.testing.assert_allclose(chunked.beliefs, whole.beliefs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(chunked.log_evidence, whole.log_evidence, rtol=1e-10)
    np.testing.assert_allclose(chunked.entropy, whole.entropy, atol=1e-10)
    # an impossible observation in the third chunk is reported at its step in the sequence
    b = whole.beliefs[599]
    impossible = next(o for o in range(pomdp.num_observations)
                      if np.all((b @ pomdp.T[actions[600]]) * pomdp.O[actions[600], :, o] == 0))
    broken = list(observations)
    broken[600] = impossible
    with pytest.raises(ZeroEvidenceError, match="step 600"):
        f.run(actions, broken, progress=True, chunk=256)
