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
    """Per-group count and sum of ``values`` over valid rows (masked sums; fixed shapes).

    Args:
        values: ``[capacity]`` observations.
        groups: ``[capacity]`` int group (arm) of each row.
        mask: ``[capacity]`` bool, valid rows.
        num_groups: static number of groups.

    Returns:
        ``(count, total)``, each ``[num_groups]``.
    """
    onehot = (groups[:, None] == jnp.arange(num_groups)) & mask[:, None]
    w = onehot.astype(values.dtype)
    return w.sum(0), (w * values[:, None]).sum(0)


def sample(key: jax.Array, post: Normal) -> jax.Array:
    """One draw from the (factorised) Gaussian posterior."""
    return post.mean + post.std * jax.random.normal(key, jnp.shape(post.mean), jnp.result_type(post.mean))


def mahalanobis2(theta: jax.Array, post: Normal) -> jax.Array:
    """``(theta - m)' Lambda (theta - m)`` for the factorised posterior: ``sum ((theta - m) / s)^2``.

    For an exact draw it is chi^2 with ``theta.size`` degrees of freedom (mean ``theta.size``): the
    sampler-accuracy metric ``posterior_z2`` of the experiments.
    """
    return jnp.sum(jnp.square((theta - post.mean) / post.std))
