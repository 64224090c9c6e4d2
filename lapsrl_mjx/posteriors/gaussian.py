"""Exact conjugate posterior of Gaussian means with known noise variance (Thompson sampling / PSRL).

Prior ``mu ~ N(m0, s0^2)``, observations ``x_i ~ N(mu, sigma^2)``:

    precision = 1 / s0^2 + n / sigma^2
    mean      = (m0 / s0^2 + sum_i x_i / sigma^2) / precision
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class Normal(NamedTuple):
    mean: jax.Array
    std: jax.Array


def posterior(prior_mean, prior_std, noise_std, count, total) -> Normal:
    """Posterior from sufficient statistics (``count`` and ``total`` broadcast; e.g. one entry per arm)."""
    prec = 1.0 / prior_std**2 + count / noise_std**2
    mean = (prior_mean / prior_std**2 + total / noise_std**2) / prec
    return Normal(mean, 1.0 / jnp.sqrt(prec))


def grouped_stats(values: jax.Array, groups: jax.Array, mask: jax.Array, num_groups: int):
    """Per-group ``(count, total)`` ``[num_groups]`` of ``values`` ``[capacity]`` over the rows ``mask``
    keeps; ``groups`` ``[capacity]`` is each row's int group (arm), ``num_groups`` static."""
    onehot = (groups[:, None] == jnp.arange(num_groups)) & mask[:, None]
    w = onehot.astype(values.dtype)
    return w.sum(0), (w * values[:, None]).sum(0)


def sample(key: jax.Array, post: Normal) -> jax.Array:
    """One draw from the (factorised) Gaussian posterior."""
    return post.mean + post.std * jax.random.normal(key, jnp.shape(post.mean), jnp.result_type(post.mean))


def mahalanobis2(theta: jax.Array, post: Normal) -> jax.Array:
    """``sum ((theta - m) / s)^2``: chi^2 with ``theta.size`` degrees of freedom for an exact draw (the
    bandit's ``posterior_z2``)."""
    return jnp.sum(jnp.square((theta - post.mean) / post.std))
