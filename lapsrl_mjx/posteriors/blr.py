"""Exact Bayesian linear regression for a linear-Gaussian model (the PSRL baseline for Cartpole).

Model: ``s' = W x + e`` with ``x = [s, a]`` (``[p]``, here ``p = 5``), ``W = [A B]`` (``[q, p]``, here
``q = 4``), noise ``e ~ N(0, sigma^2 I_q)`` with known ``sigma`` (0.5 in the paper), prior
``W_ij ~ N(0, s0^2)`` iid (``s0 = 1``). The rows ``w_j`` of ``W`` are a priori independent and share
the design ``X``, so the posterior factorises over rows with one shared precision:

    Lambda = I_p / s0^2 + X'X / sigma^2                     (p x p)
    M      = (Lambda^{-1} X'Y / sigma^2)'                    (q x p; row j = posterior mean of w_j)
    Cov(w_j) = Lambda^{-1}  for every row j, rows independent (vec-cov = I_q kron Lambda^{-1})

(Minka 2000.) ``X`` ``[cap, p]`` and ``Y`` ``[cap, q]`` are a buffer's, ``count`` valid leading rows.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.linalg import cho_solve, solve_triangular


class BLRPosterior(NamedTuple):
    """Posterior over ``W`` (``[q, p]``)."""

    mean: jax.Array  # [q, p]
    precision_chol: jax.Array  # [p, p], lower Cholesky factor L of the shared precision Lambda = L L'

    @property
    def cov(self) -> jax.Array:
        """``[p, p]`` covariance of each row of ``W`` (``Lambda^{-1}``)."""
        eye = jnp.eye(self.precision_chol.shape[0], dtype=self.precision_chol.dtype)
        return cho_solve((self.precision_chol, True), eye)


def posterior(
    X: jax.Array,
    Y: jax.Array,
    count: jax.Array,
    noise_std: float | jax.Array = 0.5,
    prior_std: float | jax.Array = 1.0,
) -> BLRPosterior:
    """Conjugate posterior from the first ``count`` (traced) rows of ``X`` ``[cap, p]``, ``Y`` ``[cap, q]``;
    ``sigma = noise_std``, the zero-mean prior's ``s0 = prior_std``."""
    mask = (jnp.arange(X.shape[0]) < count).astype(X.dtype)[:, None]
    Xm = X * mask
    p = X.shape[1]
    precision = jnp.eye(p, dtype=X.dtype) / prior_std**2 + Xm.T @ Xm / noise_std**2
    chol = jnp.linalg.cholesky(precision)
    mean = cho_solve((chol, True), Xm.T @ (Y * mask) / noise_std**2).T
    return BLRPosterior(mean=mean, precision_chol=chol)


def sample(key: jax.Array, post: BLRPosterior) -> jax.Array:
    """One exact draw of ``W`` (``[q, p]``): ``w_j = m_j + L^{-T} z_j`` with ``z_j ~ N(0, I_p)``."""
    q, p = post.mean.shape
    z = jax.random.normal(key, (p, q), post.mean.dtype)
    return post.mean + solve_triangular(post.precision_chol, z, lower=True, trans="T").T


def split(W: jax.Array, state_dim: int) -> dict[str, jax.Array]:
    """``W = [A B]`` -> ``{"A": [q, state_dim], "B": [q, p - state_dim]}`` (the LQR model's theta)."""
    return {"A": W[:, :state_dim], "B": W[:, state_dim:]}


def mahalanobis2(W: jax.Array, post: BLRPosterior) -> jax.Array:
    """``sum_j (w_j - m_j)' Lambda (w_j - m_j)`` over the rows of ``W`` (``[q, p]``): chi^2 with ``q p``
    degrees of freedom for an exact draw (Cartpole's ``posterior_z2``)."""
    return jnp.sum(jnp.square((W - post.mean) @ post.precision_chol))
