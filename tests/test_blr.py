"""Bayesian linear regression against a numpy closed form (float64), with buffer padding masked."""

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx.posteriors import blr

SIGMA, S0 = 0.5, 1.0


def _data(rng, n, cap):
    W_true = rng.normal(size=(4, 5))
    X = rng.normal(size=(cap, 5))
    Y = X @ W_true.T + SIGMA * rng.normal(size=(cap, 4))
    X[n:] = 1e3 * rng.normal(size=(cap - n, 5))  # padding garbage must be ignored
    Y[n:] = np.nan
    return X, np.nan_to_num(Y, nan=7.0)


def _closed_form(X, Y):
    """Posterior over vec(W) (row-major) by the textbook formula on the full Kronecker design."""
    n = X.shape[0]
    # y = vec(Y') stacked per datum: for datum i, y_i = (I_4 kron x_i') vec_row(W)
    D = np.concatenate([np.kron(np.eye(4), X[i][None]) for i in range(n)])  # [4n, 20]
    y = Y.reshape(-1)
    prec = np.eye(20) / S0**2 + D.T @ D / SIGMA**2
    cov = np.linalg.inv(prec)
    mean = cov @ D.T @ y / SIGMA**2
    return mean.reshape(4, 5), cov


def test_posterior_matches_closed_form():
    rng = np.random.default_rng(0)
    n, cap = 37, 64
    X, Y = _data(rng, n, cap)
    post = jax.jit(blr.posterior)(jnp.asarray(X, jnp.float32), jnp.asarray(Y, jnp.float32), jnp.asarray(n))
    mean_ref, cov_ref = _closed_form(X[:n], Y[:n])
    np.testing.assert_allclose(np.asarray(post.mean), mean_ref, rtol=1e-4, atol=1e-5)
    # rows independent with the shared covariance: vec-cov = I_4 kron Cov
    np.testing.assert_allclose(np.kron(np.eye(4), np.asarray(post.cov)), cov_ref, rtol=1e-3, atol=1e-7)


def test_empty_buffer_is_prior():
    X = jnp.ones((10, 5))
    post = blr.posterior(X, jnp.ones((10, 4)), jnp.asarray(0), SIGMA, S0)
    np.testing.assert_allclose(np.asarray(post.mean), 0.0)
    np.testing.assert_allclose(np.asarray(post.cov), np.eye(5) * S0**2, rtol=1e-6)


def test_samples_have_posterior_moments():
    rng = np.random.default_rng(1)
    n = 6  # little data: a broad posterior, so moment errors are visible
    X, Y = _data(rng, n, 16)
    post = blr.posterior(jnp.asarray(X, jnp.float32), jnp.asarray(Y, jnp.float32), jnp.asarray(n))
    num = 20000
    W = jax.jit(jax.vmap(blr.sample, in_axes=(0, None)))(jax.random.split(jax.random.key(0), num), post)
    assert W.shape == (num, 4, 5)
    flat = np.asarray(W, np.float64).reshape(num, 20)
    mean_ref, cov_ref = _closed_form(X[:n], Y[:n])
    sd = np.sqrt(np.diag(cov_ref))
    # Monte-Carlo standard error of a mean is sd / sqrt(num); 5 standard errors
    np.testing.assert_array_less(np.abs(flat.mean(0) - mean_ref.reshape(-1)), 5 * sd / np.sqrt(num))
    # covariance entries: standard error of a sample covariance <= sd_i sd_j sqrt(2 / num)
    emp = np.cov(flat.T)
    tol = 5 * np.outer(sd, sd) * np.sqrt(2.0 / num)
    np.testing.assert_array_less(np.abs(emp - cov_ref), tol)


def test_split():
    W = jnp.arange(20.0).reshape(4, 5)
    theta = blr.split(W, 4)
    assert theta["A"].shape == (4, 4) and theta["B"].shape == (4, 1)
    np.testing.assert_array_equal(np.asarray(theta["B"][:, 0]), np.asarray(W[:, 4]))
