"""LQR likelihood; SARAH-LD under the N(0, 1) prior matches the exact BLR posterior."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx.models import lqr, priors
from lapsrl_mjx.posteriors import blr
from lapsrl_mjx.samplers import sarah_ld


def _buffer(rng, n, cap):
    A = rng.normal(size=(4, 4)) * 0.3 + np.eye(4)
    B = rng.normal(size=(4, 1))
    s = rng.normal(size=(cap, 4))
    a = rng.normal(size=(cap, 1))  # well-excited design: a well-conditioned posterior
    s_next = s @ A.T + a @ B.T + 0.5 * rng.normal(size=(cap, 4))
    s[n:], a[n:], s_next[n:] = 50.0, 50.0, -50.0  # padding: must be masked out
    return {k: jnp.asarray(v, jnp.float32) for k, v in (("s", s), ("a", a), ("s_next", s_next))}


def test_log_likelihood_is_gaussian_density():
    rng = np.random.default_rng(0)
    theta = {
        "A": jnp.asarray(rng.normal(size=(4, 4)), jnp.float32),
        "B": jnp.asarray(rng.normal(size=(4, 1))),
    }
    x = {
        "s": jnp.asarray(rng.normal(size=4)),
        "a": jnp.array([0.3]),
        "s_next": jnp.asarray(rng.normal(size=4)),
    }
    mu = np.asarray(theta["A"]) @ np.asarray(x["s"]) + np.asarray(theta["B"])[:, 0] * 0.3
    r = np.asarray(x["s_next"]) - mu
    ref = np.sum(-0.5 * (r / 0.5) ** 2 - math.log(0.5) - 0.5 * math.log(2 * math.pi))
    np.testing.assert_allclose(float(lqr.log_likelihood(theta, x)), ref, rtol=1e-5)
    X, Y = lqr.to_regression(jax.tree.map(lambda v: v[None], x))
    assert X.shape == (1, 5) and Y.shape == (1, 4)


def test_sarah_ld_matches_blr_posterior():
    """Many independent SARAH-LD chains from the prior vs the closed-form posterior.

    Target: N(m, Lambda^{-1}) on the 20 entries of [A B]. SARAH-LD with step ``eta`` is a Langevin
    discretisation with step ``h = eta / n`` on ``U = -log posterior``. Choices and tolerances:

    * Whitened samples ``z = L'(theta - m)`` (``Lambda = L L'``) are N(0, I_20) under the exact
      posterior, so one tolerance fits every coordinate.
    * Burn-in: the chain contracts like ``(1 - h lambda_min)^K``; ``K h lambda_min >= 10`` leaves
      ~5e-5 of the prior's initial offset (~20 in whitened units, so ~1e-3).
    * Discretisation bias: for a Gaussian target the unadjusted Langevin mean is exact and its
      variance along eigenvalue ``lambda`` is ``1 / (lambda (1 - h lambda / 2))``; with
      ``h lambda_max = 0.02`` that is <= 1% (SARAH's gradient-difference noise adds a little more;
      we allow 3%).
    * Monte-Carlo error with C independent chains: mean of a whitened coordinate has standard error
      1/sqrt(C); a whitened covariance entry has standard error <= sqrt(2/C). We allow 5 standard
      errors (over 20 + 210 entries, a false failure has probability ~1e-4).
    """
    rng = np.random.default_rng(0)
    n, cap, C = 200, 256, 2000
    data = _buffer(rng, n, cap)
    X, Y = lqr.to_regression(data)
    post = blr.posterior(X, Y, jnp.asarray(n), 0.5, 1.0)
    W_mean = np.asarray(post.mean, np.float64)
    L = np.asarray(post.precision_chol, np.float64)
    lam = np.linalg.eigvalsh(L @ L.T)
    h = 0.02 / lam.max()
    K = int(math.ceil(10.0 / (h * lam.min())))
    assert K < 2000  # a well-conditioned design keeps the test fast

    prior = priors.Gaussian(0.0, 1.0)
    template = lqr.init_theta()

    def chain(key):
        k_init, k_run = jax.random.split(key)
        init = priors.sample_prior(k_init, prior, template)
        theta, info = sarah_ld.sample(
            k_run,
            lqr.log_likelihood,
            lambda t: priors.log_prior(prior, t),
            data,
            jnp.asarray(n),
            init,
            step_size=h * n,
            num_steps=K,
            max_steps=K,
        )
        return jnp.concatenate([theta["A"], theta["B"]], axis=1), info

    W, info = jax.jit(jax.vmap(chain))(jax.random.split(jax.random.key(1), C))
    assert int(info.num_steps[0]) == K and not bool(jnp.any(info.capped))
    assert bool(jnp.all(info.grad_evals > 0))
    # whiten each row of W: rows are independent with precision Lambda
    D = np.asarray(W, np.float64) - W_mean  # [C, 4, 5]
    Z = np.einsum("ij,crj->cri", L.T, D).reshape(C, 20)
    se = 1.0 / math.sqrt(C)
    np.testing.assert_array_less(np.abs(Z.mean(0)), 5 * se)
    cov = np.cov(Z.T)
    tol = 5 * math.sqrt(2.0 / C) + 0.03 * np.eye(20)
    np.testing.assert_array_less(np.abs(cov - np.eye(20)), tol)
    # and in the original coordinates, the mean of [A B] (a readable summary)
    post_sd = np.sqrt(np.diag(np.asarray(post.cov)))[None, :]
    err = np.abs(np.asarray(W, np.float64).mean(0) - W_mean)
    np.testing.assert_array_less(err, np.broadcast_to(5 * post_sd * se, err.shape))
