"""Linear-Gaussian (LQR) transition model for Cartpole: ``s' = A s + B a + e``, ``e ~ N(0, sigma^2 I)``.

``theta = {"A": [4, 4], "B": [4, 1]}``; the paper's error std is 0.5. One datum is ``x = {"s": [4], "a":
[1], "s_next": [4]}``; with a Gaussian prior the posterior is ``posteriors/blr.py``'s regression.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from lapsrl_mjx.models import priors

NOISE_STD = 0.5
STATE_DIM = 4
ACTION_DIM = 1


def init_theta(dtype=jnp.float32) -> dict[str, jax.Array]:
    """Zeros shaped like theta (a template for priors and ``ravel_pytree``)."""
    return {"A": jnp.zeros((STATE_DIM, STATE_DIM), dtype), "B": jnp.zeros((STATE_DIM, ACTION_DIM), dtype)}


def predict(theta: dict[str, jax.Array], s: jax.Array, a: jax.Array) -> jax.Array:
    """Model mean of the next state, ``A s + B a`` (``[4]``)."""
    return theta["A"] @ s + theta["B"] @ a


def log_likelihood(theta: dict[str, jax.Array], x: dict[str, Any], noise_std: float = NOISE_STD) -> jax.Array:
    """Gaussian log density of ``x["s_next"]`` under ``N(A s + B a, noise_std^2 I)`` (scalar)."""
    return jnp.sum(priors.normal_log_density(x["s_next"], predict(theta, x["s"], x["a"]), noise_std))


def to_regression(data: dict[str, jax.Array]) -> tuple[jax.Array, jax.Array]:
    """Buffer rows ``{"s": [c, 4], "a": [c, 1], "s_next": [c, 4]}`` -> ``(X = [s a] [c, 5], Y = s_next)``."""
    return jnp.concatenate([data["s"], data["a"]], axis=-1), data["s_next"]
