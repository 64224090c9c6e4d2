"""Priors over parameter pytrees: Gaussian and Gaussian mixtures, the same univariate prior on every entry
(as in the paper's experiments). The paper writes N(mean, variance); these records, and the sweep files,
store the *standard deviation*.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from lapsrl_mjx import settings


class Gaussian(NamedTuple):
    """Elementwise N(mean, std**2)."""

    mean: float = 0.0
    std: float = 1.0


class Mixture(NamedTuple):
    """Elementwise sum_k weights[k] N(means[k], stds[k]**2)."""

    weights: tuple[float, ...]
    means: tuple[float, ...]
    stds: tuple[float, ...]


Prior = Gaussian | Mixture


def normal_log_density(x: jax.Array, mean: Any, std: Any) -> jax.Array:
    """Elementwise log density of ``N(mean, std**2)`` at ``x`` (broadcast): the package's one."""
    z = (x - mean) / std
    return -0.5 * z * z - jnp.log(std) - 0.5 * math.log(2.0 * math.pi)


def log_density_1d(prior: Prior, x: jax.Array) -> jax.Array:
    """Log density of the univariate prior at every entry of ``x`` (same shape as ``x``)."""
    if isinstance(prior, Gaussian):
        return normal_log_density(x, prior.mean, prior.std)
    w = jnp.asarray(prior.weights, x.dtype)
    m = jnp.asarray(prior.means, x.dtype)
    s = jnp.asarray(prior.stds, x.dtype)
    comp = normal_log_density(x[..., None], m, s) + jnp.log(w)
    return jax.nn.logsumexp(comp, axis=-1)


def log_prior(prior: Prior, theta: Any) -> jax.Array:
    """Log prior density of a parameter pytree (sum over all entries of all leaves)."""
    flat, _ = ravel_pytree(theta)
    return jnp.sum(log_density_1d(prior, flat))


def sample_prior(key: jax.Array, prior: Prior, like: Any) -> Any:
    """Draw one parameter pytree shaped like ``like`` from the elementwise prior."""
    flat, unravel = ravel_pytree(like)
    k_comp, k_noise = jax.random.split(key)
    eps = jax.random.normal(k_noise, flat.shape, flat.dtype)
    if isinstance(prior, Gaussian):
        return unravel(prior.mean + prior.std * eps)
    logits = jnp.log(jnp.asarray(prior.weights, flat.dtype))
    comp = jax.random.categorical(k_comp, logits, shape=flat.shape)
    m = jnp.asarray(prior.means, flat.dtype)[comp]
    s = jnp.asarray(prior.stds, flat.dtype)[comp]
    return unravel(m + s * eps)


@dataclasses.dataclass(frozen=True)
class PriorSettings:
    """The prior of a sweep variant (a config part, ``[prior]`` in sweep files): ``kind`` ``"gaussian"``,
    N(mean, std^2), or ``"mixture"``, ``weight`` N(mean1, std1^2) + (1 - ``weight``) N(mean2, std2^2)."""

    kind: str = field(default="gaussian", metadata={"choices": ("gaussian", "mixture"), "legacy": "prior"})
    mean: float = field(default=0.0, metadata={"legacy": "prior_mean"})
    std: float = field(default=1.0, metadata={**settings.STRICT, "legacy": "prior_std"})
    weight: float = field(default=0.5, metadata={**settings.UNIT, "legacy": "mixture_weight"})
    mean1: float = field(default=0.0, metadata={"legacy": "mixture_mean1"})
    std1: float = field(default=1.0, metadata={**settings.STRICT, "legacy": "mixture_std1"})
    mean2: float = field(default=1.0, metadata={"legacy": "mixture_mean2"})
    std2: float = field(default=0.5, metadata={**settings.STRICT, "legacy": "mixture_std2"})

    def __post_init__(self):
        settings.check(self)

    def record(self) -> Prior:
        """The prior as :class:`Gaussian` or :class:`Mixture` (what :func:`log_prior` takes)."""
        if self.kind == "gaussian":
            return Gaussian(self.mean, self.std)
        w = self.weight
        return Mixture((w, 1.0 - w), (self.mean1, self.mean2), (self.std1, self.std2))
