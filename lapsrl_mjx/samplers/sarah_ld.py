"""SARAH-LD: variance-reduced stochastic gradient Langevin dynamics (paper Algorithm 4).

Kinoshita & Suzuki (2022), in the paper's Bayesian notation. The target is the posterior
``nu(theta) ∝ exp(-n F(theta))`` with ``F = (1/n) sum_i f_i`` and
``f_i(theta) = -log p(x_i | theta) - log pi(theta) / n``. One epoch of length ``m``:

    v        = grad F(theta^(s))                                 (full gradient, n per-datum grads)
    theta   <- theta - eta v + sqrt(2 eta / n) eps
    repeat m - 1 times, with a fresh minibatch I of size B:
        v      <- (1/B) sum_{i in I} [grad f_i(theta_k) - grad f_i(theta_{k-1})] + v   (2B grads)
        theta  <- theta - eta v + sqrt(2 eta / n) eps

Shapes are fixed: the data live in a buffer of static capacity with ``num_data`` valid rows, full
gradients are masked sums over the buffer, and the minibatch has a static cap (``ceil(sqrt(capacity))``
unless ``batch_size`` is given) with the first ``B`` entries weighted. Minibatch indices are drawn
uniformly *with* replacement from the ``n`` valid rows: an unbiased estimate like the paper's
without-replacement subset, and O(B) instead of O(capacity) per step under a traced ``n``.

The number of steps is traced (it comes from the Algorithm 3 schedule) and bounded by the static
``max_steps``. The prior's share ``log pi / n`` is the same for every datum, so its minibatch average
is exact; it is computed once per step rather than B times. With ``n = 0`` the chain targets the
prior (``gamma = max(n, 1)``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree


class Info(NamedTuple):
    """What one call of :func:`sample` did.

    Attributes:
        grad_evals: int32, per-datum gradient evaluations (the paper's gradient complexity):
            ``n`` per full gradient plus ``2 B`` per inner step.
        num_steps: Langevin steps actually taken (``min(requested, max_steps)``).
        requested_steps: steps the caller asked for (before the cap).
        capped: whether ``max_steps`` bound.
    """

    grad_evals: jax.Array
    num_steps: jax.Array
    requested_steps: jax.Array
    capped: jax.Array


def _ceil_sqrt(n: jax.Array) -> jax.Array:
    r = jnp.ceil(jnp.sqrt(n.astype(jnp.float32))).astype(jnp.int32)
    # guard against float rounding: smallest r with r*r >= n
    r = jnp.where((r - 1) * (r - 1) >= n, r - 1, r)
    r = jnp.where(r * r < n, r + 1, r)
    return jnp.maximum(r, 1)


def sample(
    key: jax.Array,
    log_likelihood: Callable[[Any, Any], jax.Array],
    log_prior: Callable[[Any], jax.Array],
    data: Any,
    num_data: jax.Array,
    init: Any,
    *,
    step_size: jax.Array | float,
    num_steps: jax.Array | int,
    max_steps: int = 100_000,
    batch_size: int | None = None,
    epoch_length: jax.Array | int | None = None,
) -> tuple[Any, Info]:
    """Run SARAH-LD from ``init`` and return the last iterate as the posterior sample.

    Args:
        key: PRNG key (typed or raw); used once, never stored.
        log_likelihood: ``log_likelihood(theta, x) -> scalar`` for ONE datum ``x`` (a row of ``data``).
            Prefer dense forms to indexing ``theta`` by a datum field (``theta @ one_hot(i)``, not
            ``theta[i]``): the index's gradient is a scatter-add, which made vmapped chains 4x
            slower on a GPU (docs/performance.md, "Bandit on the GPU").
        log_prior: ``log_prior(theta) -> scalar`` log prior density.
        data: pytree whose leaves have leading axis ``capacity``; rows ``>= num_data`` are padding.
        num_data: int scalar (traced), ``n``, the number of valid rows.
        init: initial sample ``rho_0`` (a parameter pytree; chained or from the prior).
        step_size: ``eta`` (traced scalar).
        num_steps: ``K`` (traced scalar; rounded down, clipped to ``[0, max_steps]``).
        max_steps: static cap on the number of steps.
        batch_size: static minibatch size ``B``; default ``ceil(sqrt(n))`` (traced, capped at
            ``ceil(sqrt(capacity))``), as in the paper's Theorem.
        epoch_length: epoch length ``m``; default ``ceil(sqrt(n))``.

    Returns:
        ``(theta, info)``: the sample (same structure as ``init``) and an :class:`Info`.
    """
    flat0, unravel = ravel_pytree(init)
    dtype = flat0.dtype
    capacity = jax.tree.leaves(data)[0].shape[0]
    n = jnp.asarray(num_data, jnp.int32)
    gamma = jnp.maximum(n, 1).astype(dtype)
    eta = jnp.asarray(step_size, dtype)
    noise_scale = jnp.sqrt(2.0 * eta / gamma)

    requested = jnp.floor(jnp.maximum(jnp.asarray(num_steps, jnp.float32), 0.0))
    capped = requested > max_steps
    total = jnp.minimum(requested, float(max_steps)).astype(jnp.int32)

    if batch_size is None:
        b_cap = max(1, math.isqrt(max(capacity - 1, 0)) + 1)
        b = jnp.minimum(_ceil_sqrt(n), b_cap)
    else:
        b_cap = int(batch_size)
        b = jnp.asarray(b_cap, jnp.int32)
    m = _ceil_sqrt(n) if epoch_length is None else jnp.maximum(jnp.asarray(epoch_length, jnp.int32), 1)
    valid = (jnp.arange(capacity) < n).astype(dtype)
    has_data = (n > 0).astype(dtype)
    batch_w = (jnp.arange(b_cap) < b).astype(dtype) / b.astype(dtype) * has_data

    def loglik_sum(flat, rows, weights):
        theta = unravel(flat)
        ll = jax.vmap(lambda x: log_likelihood(theta, x))(rows)
        return jnp.sum(weights * ll)

    grad_loglik_sum = jax.grad(loglik_sum)
    grad_log_prior = jax.grad(lambda flat: log_prior(unravel(flat)))

    def full_grad(flat):  # grad F = -(sum_i grad log p(x_i) + grad log pi) / n
        return -(grad_loglik_sum(flat, data, valid) + grad_log_prior(flat)) / gamma

    def batch_diff(flat_new, flat_old, k):  # (1/B) sum_I [grad f_i(new) - grad f_i(old)]
        idx = jax.random.randint(jax.random.fold_in(key, 2 * k + 1), (b_cap,), 0, jnp.maximum(n, 1))
        rows = jax.tree.map(lambda d: d[idx], data)
        g_new = grad_loglik_sum(flat_new, rows, batch_w) + grad_log_prior(flat_new) / gamma
        g_old = grad_loglik_sum(flat_old, rows, batch_w) + grad_log_prior(flat_old) / gamma
        return -(g_new - g_old)

    def langevin(flat, v, k):
        eps = jax.random.normal(jax.random.fold_in(key, 2 * k), flat.shape, dtype)
        return flat - eta * v + noise_scale * eps

    def inner(carry):
        k, end, flat, flat_prev, v = carry
        v = batch_diff(flat, flat_prev, k) + v
        return k + 1, end, langevin(flat, v, k), flat, v

    def epoch(carry):
        k, flat = carry
        v = full_grad(flat)
        new = langevin(flat, v, k)
        end = jnp.minimum(k + m, total)
        k, _, new, _, _ = jax.lax.while_loop(lambda c: c[0] < c[1], inner, (k + 1, end, new, flat, v))
        return k, new

    _, flat = jax.lax.while_loop(lambda c: c[0] < total, epoch, (jnp.zeros((), jnp.int32), flat0))

    epochs = (total + m - 1) // m
    inner_steps = total - epochs
    grad_evals = epochs * n + 2 * inner_steps * b * (n > 0)
    info = Info(grad_evals, total, requested.astype(jnp.float32), capped)
    return unravel(flat), info
