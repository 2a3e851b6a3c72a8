"""Benchmark: one Bayes-filter belief update, ours against pomdp_py and scipy.sparse.

1. sunysb (300 states, ../shared/data/pomdp/sunysb.pomdp): one ``BayesFilter.step`` call
   (jitted, compiled before timing; the public call with its input checks) and one update
   inside ``BayesFilter.run`` over 1000 steps, against ``pomdp_py.update_histogram_belief``
   on the same arrays.  Target: >= 1000x faster.
2. A random sparse graph of 100,000 nodes with 4 out-neighbours per node (random targets,
   random weights, rows normalised) and a random observation table: ``step`` against
   scipy.sparse CSR ``x = Pᵀ b; x *= lik; x /= x.sum()``.  Target: no slower than scipy.

Both sides run in the same process, medians of several repeats; ratios are the last lines.
Run: ``python benchmarks/filter.py`` (float64, as the tests; ``--x32`` for float32 on our
side — scipy then gets float32 arrays too).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--x32", action="store_true", help="float32 (jax_enable_x64 off)")
parser.add_argument("--repeats", type=int, default=7)
parser.add_argument("--sync-dispatch", action="store_true",
                    help="jax_cpu_enable_async_dispatch off (lower latency of one call)")
args = parser.parse_args()
jax.config.update("jax_enable_x64", not args.x32)
jax.config.update("jax_cpu_enable_async_dispatch", not args.sync_dispatch)

import pomdp_py  # noqa: E402

from bayesprog.dynamic import BayesFilter, filter_step  # noqa: E402
from bayesprog.observations import TableObservation  # noqa: E402
from bayesprog.pomdp_format import read_pomdp  # noqa: E402
from bayesprog.transitions import SparseTransition  # noqa: E402

DTYPE = np.float32 if args.x32 else np.float64


def median_seconds(cases: dict, repeats: int = args.repeats) -> dict:
    """For each ``name: (fn, number)``, the median over ``repeats`` of the mean time of
    ``number`` calls; the cases alternate within each repeat, so that a load that comes
    and goes on the machine falls on all of them alike."""
    for fn, _ in cases.values():
        jax.block_until_ready(fn())
    times: dict = {name: [] for name in cases}
    for _ in range(repeats):
        for name, (fn, number) in cases.items():
            start = time.perf_counter()
            for _ in range(number):
                out = fn()
            jax.block_until_ready(out)
            times[name].append((time.perf_counter() - start) / number)
    return {name: statistics.median(t) for name, t in times.items()}


class ArrayTransitionModel(pomdp_py.TransitionModel):
    def __init__(self, T):
        self.T = T.tolist()

    def probability(self, next_state, state, action):
        return self.T[action][state][next_state]


class ArrayObservationModel(pomdp_py.ObservationModel):
    def __init__(self, O):
        self.O = O.tolist()

    def probability(self, observation, next_state, action):
        return self.O[action][next_state][observation]


def bench_sunysb() -> tuple[float, float]:
    pomdp = read_pomdp(ROOT.parent / "shared" / "data" / "pomdp" / "sunysb.pomdp")
    f = BayesFilter.from_pomdp(pomdp)
    rng = np.random.default_rng(0)
    belief = rng.dirichlet(np.ones(pomdp.num_states))
    action = 1
    observation = int(np.argmax((belief @ pomdp.T[action]) @ pomdp.O[action]))
    ours = f.step(belief, action=action, observation=observation)

    tm, om = ArrayTransitionModel(pomdp.T), ArrayObservationModel(pomdp.O)
    histogram = pomdp_py.Histogram({s: float(p) for s, p in enumerate(belief)})
    theirs = pomdp_py.update_histogram_belief(histogram, action, observation, om, tm)
    diff = max(abs(ours[s] - theirs[s]) for s in range(pomdp.num_states))

    # A recorded sequence of 1000 updates through run (lax.scan), per update.
    steps = 1000
    actions = rng.integers(0, pomdp.num_actions, steps).tolist()
    observations, b = [], belief
    for a in actions:      # the most likely observation: always possible
        o = int(np.argmax((b @ pomdp.T[a]) @ pomdp.O[a]))
        b = f.step(b, a, o)
        observations.append(o)
    t = median_seconds({
        "step": (lambda: f.step(belief, action=action, observation=observation), 1000),
        "run": (lambda: f.run(actions, observations, belief=belief).final, 3),
        "pomdp_py": (lambda: pomdp_py.update_histogram_belief(histogram, action, observation,
                                                              om, tm), 3)})
    per_update = t["run"] / steps
    kind = type(f.transition).__name__
    print(f"sunysb ({pomdp.num_states} states, {kind}): BayesFilter.step "
          f"{t['step'] * 1e6:.1f} us per call, BayesFilter.run {per_update * 1e6:.1f} us per "
          f"update ({steps} steps), pomdp_py.update_histogram_belief "
          f"{t['pomdp_py'] * 1e3:.2f} ms, max |diff| {diff:.1e}")
    return t["pomdp_py"] / t["step"], t["pomdp_py"] / per_update


def bench_sparse_graph(n: int = 100_000, k: int = 4, observations: int = 8):
    rng = np.random.default_rng(1)
    src = np.repeat(np.arange(n), k)
    dst = rng.integers(0, n, size=n * k)
    weight = rng.random(n * k) + 0.1
    transition = SparseTransition.from_edges(n, [(src, dst, weight)])
    table = rng.random((n, observations)) + 1e-3
    f = BayesFilter(transition, TableObservation.from_array(table))
    belief = rng.dirichlet(np.ones(n))
    obs = 3

    P = sp.csr_matrix((weight, (src, dst)), shape=(n, n))
    P = sp.diags(1.0 / np.asarray(P.sum(axis=1)).ravel()) @ P
    PT = P.T.tocsr().astype(DTYPE)
    b, lik = belief.astype(DTYPE), np.ascontiguousarray(table[:, obs]).astype(DTYPE)

    def scipy_step():
        x = PT @ b
        x *= lik
        x /= x.sum()
        return x

    ours = f.step(belief, action=0, observation=obs)
    diff = float(np.max(np.abs(ours - scipy_step())))

    # The compiled update alone, on arrays already on the device (no input checks).
    core = jax.jit(filter_step)
    b_dev = jax.numpy.asarray(belief, dtype=DTYPE)
    a_dev, o_dev = np.int32(0), np.int32(obs)

    def core_step():
        return core(f.transition, f.observation, b_dev, a_dev, o_dev)[0]

    t = median_seconds({
        "scipy": (scipy_step, 100),
        "step": (lambda: f.step(belief, action=0, observation=obs), 100),
        "core": (core_step, 100)})
    print(f"random graph ({n} nodes, {k} out-neighbours, {transition.slots} slots + "
          f"{transition.coo_src.shape[1]} remainder edges): scipy CSR {t['scipy'] * 1e6:.0f} "
          f"us, BayesFilter.step {t['step'] * 1e6:.0f} us (numpy in and out, input checks), "
          f"compiled update {t['core'] * 1e6:.0f} us, max |diff| {diff:.1e}")
    return t["scipy"] / t["step"], t["scipy"] / t["core"]


if __name__ == "__main__":
    print(f"jax {jax.__version__}, {jax.devices()[0].platform}, "
          f"{'float32' if args.x32 else 'float64'}, "
          f"{'synchronous' if args.sync_dispatch else 'asynchronous'} dispatch, "
          f"medians of {args.repeats} repeats")
    sunysb_step, sunysb_run = bench_sunysb()
    step_ratio, core_ratio = bench_sparse_graph()
    print(f"ratio sunysb pomdp_py / BayesFilter.step: {sunysb_step:.0f}x (target >= 1000x)")
    print(f"ratio sunysb pomdp_py / BayesFilter.run per update: {sunysb_run:.0f}x "
          "(target >= 1000x)")
    print(f"ratio 100k graph scipy / BayesFilter.step: {step_ratio:.2f}x (target >= 1x)")
    print(f"ratio 100k graph scipy / compiled update: {core_ratio:.2f}x (target >= 1x)")
