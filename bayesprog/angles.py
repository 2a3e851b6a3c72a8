"""Densities and mixtures in angle space (thesis §4.3.1.3–4.3.1.4).

A component is a Gaussian of the circular distance to its mean, truncated to the circle:

    p(x | μ, σ) = η exp(−dist_AS(μ, x)² / 2σ²),   η = 1 / (√(2π) σ erf(π / (√2 σ)))   (eq. 4.5, 4.7)

so it integrates to one over any interval of length 2π, whatever σ.  A mixture is
P_MOG(x) = Σ_k w_k p(x | μ_k, σ_k) (eq. 4.3) and is fitted by EM in angle space (eq. 4.12–4.14).

All angles are in radians; densities are per radian.
"""

from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import erf, logsumexp

__all__ = [
    "MixtureFit",
    "angle_diff",
    "fit_mixture",
    "mixture_logpdf",
    "wrapped_normal_logpdf",
]

_TWO_PI = 2.0 * math.pi
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def angle_diff(a: jax.Array, b: jax.Array) -> jax.Array:
    """dist_AS(a, b): the signed shortest rotation from angle a to angle b, in [-π, π) radians."""
    return jnp.mod(jnp.asarray(b) - jnp.asarray(a) + jnp.pi, _TWO_PI) - jnp.pi


def _log_eta(sigma: jax.Array) -> jax.Array:
    """log η(σ) of eq. 4.7, the normaliser of one component on the circle."""
    return -_LOG_SQRT_2PI - jnp.log(sigma) - jnp.log(erf(jnp.pi / (jnp.sqrt(2.0) * sigma)))


def wrapped_normal_logpdf(x: jax.Array, mean: jax.Array, sigma: jax.Array) -> jax.Array:
    """log p(x | μ, σ) of one angle-space component (eq. 4.5 with η of eq. 4.7), per radian."""
    d = angle_diff(mean, x)
    return _log_eta(sigma) - 0.5 * (d / sigma) ** 2


def mixture_logpdf(
    x: jax.Array, weights: jax.Array, means: jax.Array, sigmas: jax.Array
) -> jax.Array:
    """log P_MOG(x) = log Σ_k w_k p(x | μ_k, σ_k) (eq. 4.3).

    The components lie on the last axis of ``weights``/``means``/``sigmas``; ``x`` broadcasts
    against the leading axes, so x of shape (..., ) with parameters (..., k) gives (...,).
    """
    x = jnp.asarray(x)[..., None]
    log_w = jnp.log(jnp.asarray(weights))
    return logsumexp(log_w + wrapped_normal_logpdf(x, means, sigmas), axis=-1)


class MixtureFit(NamedTuple):
    """Result of :func:`fit_mixture`, with the group axes of the data leading.

    weights, means (radians in [-π, π)), sigmas (radians): (..., k); log_likelihood: the
    final Σ_i log P_MOG(x_i) of the unmasked data, (...,); history: the log-likelihood before
    each EM iteration (constant once converged), (..., max_iter); iterations: (...,).
    """

    weights: np.ndarray
    means: np.ndarray
    sigmas: np.ndarray
    log_likelihood: np.ndarray
    history: np.ndarray
    iterations: np.ndarray


def _initial_means(x: np.ndarray, k: int, rng: np.random.Generator | None) -> np.ndarray:
    """Starting means for one group: quantiles of the data cut at its largest empty arc.

    Cutting at the largest gap keeps a cluster that straddles ±π in one piece; with ``rng``,
    k distinct data points are drawn instead (for restarts).
    """
    if x.size == 0:
        return np.linspace(-math.pi, math.pi, k, endpoint=False) + math.pi / k
    if rng is not None:
        return rng.choice(x, size=k, replace=x.size < k)
    s = np.sort(np.mod(x + math.pi, _TWO_PI) - math.pi)
    gaps = np.diff(np.concatenate([s, s[:1] + _TWO_PI]))
    start = (int(np.argmax(gaps)) + 1) % s.size
    unrolled = np.concatenate([s[start:], s[:start] + _TWO_PI])
    q = np.quantile(unrolled, (np.arange(k) + 0.5) / k)
    return np.mod(q + math.pi, _TWO_PI) - math.pi


def _sigma_candidates(s: jax.Array, d2: jax.Array, min_sigma: float, max_sigma: float):
    """Candidates for the M-step of σ given the weighted sum of squared distances.

    The plain update σ² = Σ r d² / Σ r (eq. 4.14) ignores that η depends on σ; a few
    fixed-point steps of the exact stationarity condition σ² = (D/S) / (1 − c(σ)),
    c(σ) = 2u e^{−u²} / (√π erf u), u = π / (√2 σ), correct it for wide components.
    """
    plain = jnp.sqrt(jnp.where(s > 0, d2 / jnp.where(s > 0, s, 1.0), min_sigma**2))
    plain = jnp.clip(plain, min_sigma, max_sigma)
    sigma = plain
    for _ in range(8):
        u = jnp.pi / (jnp.sqrt(2.0) * sigma)
        c = 2.0 * u * jnp.exp(-(u**2)) / (jnp.sqrt(jnp.pi) * erf(u))
        ratio = jnp.where(s > 0, d2 / jnp.where(s > 0, s, 1.0), min_sigma**2)
        sigma = jnp.clip(jnp.sqrt(ratio / jnp.maximum(1.0 - c, 1e-6)), min_sigma, max_sigma)
    return plain, sigma


def _component_q(s: jax.Array, d2: jax.Array, sigma: jax.Array) -> jax.Array:
    """The part of the EM auxiliary function that depends on one component's σ."""
    return s * _log_eta(sigma) - d2 / (2.0 * sigma**2)


def _em_group(x, mask, means0, max_iter: int, tol: float, min_sigma: float, max_sigma: float):
    """EM (eq. 4.12–4.14) for one group; a generalised EM whose every M-step keeps or raises
    the auxiliary function, so the log-likelihood never decreases."""
    k = means0.shape[0]
    n = jnp.maximum(jnp.sum(mask), 1.0)

    def log_joint(params):
        w, mu, sig = params
        lp = jnp.log(w) + wrapped_normal_logpdf(x[:, None], mu, sig)
        return lp, jnp.sum(mask * logsumexp(lp, axis=1))

    def update(params):
        _, mu, sig = params
        lp, ll = log_joint(params)
        r = jnp.exp(lp - logsumexp(lp, axis=1, keepdims=True)) * mask[:, None]
        s = jnp.sum(r, axis=0)
        has = s > 0
        w_new = jnp.where(has, s / n, 0.0)
        d_old = angle_diff(mu, x[:, None])
        step = jnp.sum(r * d_old, axis=0) / jnp.where(has, s, 1.0)
        mu_try = angle_diff(0.0, mu + step)
        d2_old = jnp.sum(r * d_old**2, axis=0)
        d2_try = jnp.sum(r * angle_diff(mu_try, x[:, None]) ** 2, axis=0)
        take = has & (d2_try <= d2_old)
        mu_new = jnp.where(take, mu_try, mu)
        d2 = jnp.where(take, d2_try, d2_old)
        plain, fixed = _sigma_candidates(s, d2, min_sigma, max_sigma)
        cands = jnp.stack([sig, plain, fixed])
        best = jnp.argmax(_component_q(s, d2, cands), axis=0)
        sig_new = jnp.where(has, jnp.take_along_axis(cands, best[None], axis=0)[0], sig)
        return (w_new, mu_new, sig_new), ll

    def body(carry, _):
        params, ll_prev, done, iters = carry
        new_params, ll = update(params)
        # ll is the likelihood of `params`; once it stops rising the group is frozen.
        converged = (iters > 0) & ((ll - ll_prev) <= tol * (1.0 + jnp.abs(ll)))
        params = jax.tree.map(lambda a, b: jnp.where(done, a, b), params, new_params)
        record = jnp.where(done, ll_prev, ll)
        iters = iters + jnp.where(done, 0, 1)
        return (params, record, done | converged, iters), record

    sigma0 = jnp.full((k,), jnp.clip(jnp.pi / (2.0 * k), min_sigma, max_sigma), x.dtype)
    w0 = jnp.full((k,), 1.0 / k, x.dtype)
    init = ((w0, means0, sigma0), jnp.asarray(-jnp.inf, x.dtype), jnp.asarray(False), 0)
    (params, _, _, iters), history = jax.lax.scan(body, init, None, length=max_iter)
    _, ll = log_joint(params)
    return params, ll, history, iters


@partial(jax.jit, static_argnames=("max_iter", "tol", "min_sigma", "max_sigma"))
def _em_batch(x, mask, means0, max_iter: int, tol: float, min_sigma: float, max_sigma: float):
    """:func:`_em_group` over the leading (group) axis, compiled once per shape and setting."""
    return jax.vmap(lambda a, b, c: _em_group(a, b, c, max_iter, tol, min_sigma, max_sigma))(
        x, mask, means0
    )


def _padded_length(n: int) -> int:
    """Data length padded to a power of two (at least 8) so nearby sizes share a compile."""
    return max(8, 1 << max(0, n - 1).bit_length())


def _keep_better(candidate, incumbent):
    """Per group, the EM result with the higher final log-likelihood."""
    better = candidate[1] > incumbent[1]
    return jax.tree.map(
        lambda a, b: jnp.where(better.reshape((-1,) + (1,) * (a.ndim - 1)), a, b),
        candidate,
        incumbent,
    )


def fit_mixture(
    x: np.ndarray,
    k: int,
    *,
    mask: np.ndarray | None = None,
    max_iter: int = 200,
    tol: float = 1e-8,
    min_sigma: float = math.radians(0.5),
    max_sigma: float = 2.0 * math.pi,
    n_init: int = 1,
    seed: int = 0,
) -> MixtureFit:
    """Fit P_MOG(x | θ) with k components by EM in angle space (eq. 4.12–4.14).

    ``x`` (..., N) holds angles in radians; every leading index is an independent group (for
    instance one per location) and ``mask`` (..., N) marks which entries are data, so ragged
    groups are fitted in one vectorised call.  σ is kept in [min_sigma, max_sigma].
    ``n_init`` > 1 adds restarts from k data points drawn with ``seed`` and keeps, per group,
    the fit with the highest log-likelihood.  Iteration stops when the log-likelihood rises by
    less than ``tol`` × (1 + |log-likelihood|).
    """
    if k < 1:
        raise ValueError(f"a mixture needs k >= 1 components, got k={k}")
    x = np.asarray(x, dtype=float)
    if x.ndim == 0:
        raise ValueError("fit_mixture needs an array of angles, got a scalar")
    m = np.ones(x.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if m.shape != x.shape:
        raise ValueError(f"mask shape {m.shape} differs from data shape {x.shape}")
    if not np.all(np.isfinite(x[m])):
        raise ValueError("fit_mixture: the angles contain NaN or inf")
    group_shape = x.shape[:-1]
    flat_x = x.reshape(-1, x.shape[-1])
    flat_m = m.reshape(-1, x.shape[-1])
    dtype = jnp.asarray(0.0).dtype
    width = _padded_length(flat_x.shape[-1])
    pad = ((0, 0), (0, width - flat_x.shape[-1]))
    xj = jnp.asarray(np.pad(np.where(flat_m, flat_x, 0.0), pad), dtype)
    mj = jnp.asarray(np.pad(flat_m, pad), dtype)
    settings = {
        "max_iter": int(max_iter),
        "tol": float(tol),
        "min_sigma": float(min_sigma),
        "max_sigma": float(max_sigma),
    }
    rng = np.random.default_rng(seed)
    best = None
    for attempt in range(max(1, n_init)):
        gen = None if attempt == 0 else rng
        starts = [_initial_means(g[gm], k, gen) for g, gm in zip(flat_x, flat_m, strict=True)]
        means0 = np.stack(starts)
        out = _em_batch(xj, mj, jnp.asarray(means0, dtype), **settings)
        if best is None:
            best = out
        else:
            best = _keep_better(out, best)
    (w, mu, sig), ll, history, iters = best
    shape_k = (*group_shape, k)
    return MixtureFit(
        weights=np.asarray(w).reshape(shape_k),
        means=np.asarray(mu).reshape(shape_k),
        sigmas=np.asarray(sig).reshape(shape_k),
        log_likelihood=np.asarray(ll).reshape(group_shape),
        history=np.asarray(history).reshape((*group_shape, max_iter)),
        iterations=np.asarray(iters).reshape(group_shape),
    )
