"""EM in angle space (thesis eq. 4.12–4.14) as a fused numba kernel, for identification.

The same generalised EM as :func:`bayesprog.angles.fit_mixture` — the same start, the same
E-step, the mean step kept only when it lowers the weighted squared distances, σ chosen
among the current value, the plain update σ² = Σ r d² / Σ r (eq. 4.14) and its fixed-point
correction for η(σ) (eq. 4.7) by the auxiliary function, the same stopping rule and
restarts — computed in two passes over the data per iteration (E-step with its sums; the
squared distances to the candidate means), over ragged groups without padding, on one core
(threads lose more than they gain on a shared two-core machine).  Agrees with
``fit_mixture`` to floating-point rounding.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from bayesprog.angles import MixtureFit, _initial_means

__all__ = ["fit_groups"]

_TWO_PI = 2.0 * math.pi
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
_CHUNK = 4096


@numba.njit(cache=True, inline="always")
def _wrap(a):
    """dist_AS for a in [-3π, 3π) (differences of angles in [-π, π)): into [-π, π)."""
    if a >= math.pi:
        return a - _TWO_PI
    if a < -math.pi:
        return a + _TWO_PI
    return a


@numba.njit(cache=True)
def _log_eta(sigma):
    return -_LOG_SQRT_2PI - math.log(sigma) - math.log(math.erf(math.pi / (math.sqrt(2.0) * sigma)))


@numba.njit(cache=True)
def _e_step(x, w, mu, sig, r, want_r):
    """Per chunk of points: Σ log P_MOG(x), and per component Σ r, Σ r d, Σ r d² (d to the
    current mean); the responsibilities into ``r`` when ``want_r``."""
    n, k = x.shape[0], mu.shape[0]
    chunks = (n + _CHUNK - 1) // _CHUNK
    part = np.zeros((chunks, 3 * k + 1))
    log_w = np.log(w)
    log_eta = np.empty(k)
    for j in range(k):
        log_eta[j] = _log_eta(sig[j])
    for c in range(chunks):
        lp = np.empty(k)
        d = np.empty(k)
        acc = part[c]
        for i in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            top = -np.inf
            for j in range(k):
                d[j] = _wrap(x[i] - mu[j])
                z = d[j] / sig[j]
                lp[j] = log_w[j] + (log_eta[j] - 0.5 * z * z)
                if lp[j] > top:
                    top = lp[j]
            shift = top if math.isfinite(top) else 0.0
            total = 0.0
            for j in range(k):
                lp[j] = math.exp(lp[j] - shift)
                total += lp[j]
            lse = math.log(total) + shift
            acc[3 * k] += lse
            for j in range(k):
                rij = lp[j] / total
                if want_r:
                    r[i, j] = rij
                acc[j] += rij
                acc[k + j] += rij * d[j]
                acc[2 * k + j] += rij * d[j] * d[j]
    return part.sum(axis=0)


@numba.njit(cache=True)
def _squared_distances(x, r, mu):
    """Per component Σ_i r_ij dist_AS(μ_j, x_i)²."""
    n, k = x.shape[0], mu.shape[0]
    chunks = (n + _CHUNK - 1) // _CHUNK
    part = np.zeros((chunks, k))
    for c in range(chunks):
        acc = part[c]
        for i in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            for j in range(k):
                d = _wrap(x[i] - mu[j])
                acc[j] += r[i, j] * d * d
    return part.sum(axis=0)


@numba.njit(cache=True)
def _q(s, d2, sigma):
    return s * _log_eta(sigma) - d2 / (2.0 * sigma * sigma)


@numba.njit(cache=True)
def _em(x, means0, max_iter, tol, min_sigma, max_sigma, history):
    """EM for one group; returns (weights, means, sigmas, final log-likelihood, iterations)
    and fills ``history`` with the log-likelihood before each iteration."""
    n, k = x.shape[0], means0.shape[0]
    nn = max(float(n), 1.0)
    w = np.full(k, 1.0 / k)
    mu = means0.copy()
    sig = np.full(k, min(max(math.pi / (2.0 * k), min_sigma), max_sigma))
    r = np.empty((n, k))
    ll_prev = -np.inf
    done = False
    iters = 0
    for it in range(max_iter):
        if done:
            history[it] = ll_prev
            continue
        sums = _e_step(x, w, mu, sig, r, True)
        s, sd, d2_old, ll = sums[:k], sums[k:2 * k], sums[2 * k:3 * k], sums[3 * k]
        mu_try = np.empty(k)
        for j in range(k):
            step = sd[j] / (s[j] if s[j] > 0 else 1.0)
            mu_try[j] = _wrap(mu[j] + step)
        d2_try = _squared_distances(x, r, mu_try)
        w_new = np.empty(k)
        mu_new = np.empty(k)
        sig_new = np.empty(k)
        for j in range(k):
            has = s[j] > 0
            w_new[j] = s[j] / nn if has else 0.0
            take = has and d2_try[j] <= d2_old[j]
            mu_new[j] = mu_try[j] if take else mu[j]
            d2 = d2_try[j] if take else d2_old[j]
            ratio = d2 / (s[j] if has else 1.0) if has else min_sigma * min_sigma
            plain = min(max(math.sqrt(ratio), min_sigma), max_sigma)
            fixed = plain
            for _ in range(8):
                u = math.pi / (math.sqrt(2.0) * fixed)
                cc = 2.0 * u * math.exp(-(u * u)) / (math.sqrt(math.pi) * math.erf(u))
                fixed = min(max(math.sqrt(ratio / max(1.0 - cc, 1e-6)), min_sigma), max_sigma)
            best = sig[j]
            best_q = _q(s[j], d2, sig[j])
            q_plain = _q(s[j], d2, plain)
            if q_plain > best_q:
                best, best_q = plain, q_plain
            if _q(s[j], d2, fixed) > best_q:
                best = fixed
            sig_new[j] = best if has else sig[j]
        converged = iters > 0 and (ll - ll_prev) <= tol * (1.0 + abs(ll))
        w, mu, sig = w_new, mu_new, sig_new
        history[it] = ll
        ll_prev = ll
        iters += 1
        done = converged
    final = _e_step(x, w, mu, sig, r, False)[3 * k]
    return w, mu, sig, final, iters


def fit_groups(
    groups: list[np.ndarray],
    k: int,
    *,
    max_iter: int,
    tol: float,
    min_sigma: float,
    max_sigma: float = 2.0 * math.pi,
    n_init: int = 1,
    seed: int = 0,
) -> MixtureFit:
    """Fit a k-component mixture in angle space to each group of angles (radians), as
    :func:`bayesprog.angles.fit_mixture` does for the rows of a padded array; results with
    a leading axis of groups."""
    g = len(groups)
    data = [np.ascontiguousarray(x, dtype=np.float64) for x in groups]
    out_w, out_mu = np.zeros((g, k)), np.zeros((g, k))
    out_sig, out_ll = np.zeros((g, k)), np.full(g, -np.inf)
    out_hist, out_it = np.zeros((g, max_iter)), np.zeros(g, dtype=np.int64)
    rng = np.random.default_rng(seed)
    for attempt in range(max(1, n_init)):
        gen = None if attempt == 0 else rng
        starts = [_initial_means(x, k, gen) for x in data]
        for i, x in enumerate(data):
            history = np.zeros(max_iter)
            w, mu, sig, ll, iters = _em(x, np.asarray(starts[i], dtype=np.float64),
                                        int(max_iter), float(tol), float(min_sigma),
                                        float(max_sigma), history)
            if attempt == 0 or ll > out_ll[i]:
                out_w[i], out_mu[i], out_sig[i], out_ll[i] = w, mu, sig, ll
                out_hist[i], out_it[i] = history, iters
    return MixtureFit(out_w, out_mu, out_sig, out_ll, out_hist, out_it)
