"""SARAH-LD (Algorithm 4) against exact posteriors.

Moment checks over many independent vmapped chains. Tolerances: each chain's last iterate is one
(approximately independent) draw, so the sample mean has Monte-Carlo standard error sd/sqrt(N) and
the sample variance var*sqrt(2/(N-1)) (Gaussian case). We allow 4 standard errors plus the known
discretisation bias of unadjusted Langevin with effective step h = eta/n on a Gaussian of precision
lam: stationary variance 1/(lam (1 - h lam / 2)), i.e. a relative bias of about h lam / 2.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lapsrl_mjx.models import priors
from lapsrl_mjx.samplers import sarah_ld

NOISE = 0.5


def gaussian_ll(theta, x):
    z = (x - theta["mu"]) / NOISE
    return -0.5 * z * z


def _data(n, capacity, mean=0.3, seed=0):
    rng = np.random.default_rng(seed)
    x = np.zeros(capacity, np.float32)
    x[:n] = rng.normal(mean, NOISE, n)
    return x


def _run(prior, x, n, eta, steps, chains, init=0.0, max_steps=None, seed=1):
    lp = lambda th: priors.log_prior(prior, th)

    def one(key):
        th, info = sarah_ld.sample(
            key,
            gaussian_ll,
            lp,
            jnp.asarray(x),
            n,
            {"mu": jnp.asarray(init, jnp.float32)},
            step_size=eta,
            num_steps=steps,
            max_steps=max_steps or steps,
        )
        return th["mu"], info

    keys = jax.random.split(jax.random.key(seed), chains)
    return jax.jit(jax.vmap(one))(keys)


def test_gaussian_posterior_moments():
    n, cap, chains = 50, 64, 4000
    x = _data(n, cap)
    lam = 1.0 + n / NOISE**2  # posterior precision
    post_mean = (x[:n].sum() / NOISE**2) / lam
    post_var = 1.0 / lam
    h_lam = 0.02
    eta = h_lam * n / lam  # effective step h = eta / n = h_lam / lam
    steps = int(8 / h_lam)  # contraction exp(-8) from the start at 0
    mu, info = _run(priors.Gaussian(0.0, 1.0), x, n, eta, steps, chains)
    mu = np.asarray(mu, np.float64)
    se_mean = math.sqrt(post_var / chains)
    assert abs(mu.mean() - post_mean) < 4 * se_mean + 1e-3 * abs(post_mean)
    rel_bias = h_lam / 2
    se_var = post_var * math.sqrt(2 / (chains - 1))
    assert abs(mu.var(ddof=1) - post_var) < 4 * se_var + 1.5 * rel_bias * post_var
    # gradient complexity: epochs of m = ceil(sqrt(50)) = 8, B = 8: n per epoch + 2B per inner step
    epochs = math.ceil(steps / 8)
    assert int(info.grad_evals[0]) == epochs * n + 2 * (steps - epochs) * 8
    assert int(info.num_steps[0]) == steps and not bool(info.capped[0])


def test_bimodal_prior_matches_quadrature():
    # few data so that the posterior keeps both prior modes: prior 0.5 N(0, 0.5^2) + 0.5 N(1, 1)
    prior = priors.Mixture((0.5, 0.5), (0.0, 1.0), (0.5, 1.0))
    n, cap, chains = 3, 8, 4000
    x = _data(n, cap, mean=0.6, seed=3)
    grid = np.linspace(-4, 5, 20001)
    logp = np.log(0.5 * np.exp(-0.5 * (grid / 0.5) ** 2) / 0.5 + 0.5 * np.exp(-0.5 * (grid - 1) ** 2))
    logp += (-0.5 * ((x[:n, None] - grid[None]) / NOISE) ** 2).sum(0)
    w = np.exp(logp - logp.max())
    w /= w.sum()
    q_mean = (w * grid).sum()
    q_var = (w * (grid - q_mean) ** 2).sum()
    q_tail = w[grid > 1.0].sum()
    lam_max = 1 / 0.25 + n / NOISE**2  # largest curvature of -log posterior
    h_lam = 0.02
    eta = h_lam * n / lam_max
    steps = 4000
    mu, _ = _run(prior, x, n, eta, steps, chains, init=0.5)
    mu = np.asarray(mu, np.float64)
    sd = math.sqrt(q_var)
    assert abs(mu.mean() - q_mean) < 4 * sd / math.sqrt(chains) + 0.01 * sd
    # non-Gaussian: se of the variance estimate from the fourth moment, plus the discretisation bias
    m4 = (w * (grid - q_mean) ** 4).sum()
    se_var = math.sqrt((m4 - q_var**2) / chains)
    assert abs(mu.var(ddof=1) - q_var) < 4 * se_var + h_lam * q_var
    se_tail = math.sqrt(q_tail * (1 - q_tail) / chains)
    assert abs((mu > 1.0).mean() - q_tail) < 4 * se_tail + 0.01


def test_no_data_samples_the_prior():
    x = np.zeros(8, np.float32)
    mu, info = _run(priors.Gaussian(2.0, 0.5), x, 0, 0.01, 3000, 3000)
    mu = np.asarray(mu, np.float64)
    assert abs(mu.mean() - 2.0) < 4 * 0.5 / math.sqrt(3000)
    assert abs(mu.std() - 0.5) < 0.05
    assert int(info.grad_evals[0]) == 0  # no per-datum gradients without data


def test_cap_and_traced_steps_do_not_retrace():
    x = _data(20, 32)
    traces = []

    def f(key, n, eta, steps):
        traces.append(1)
        return sarah_ld.sample(
            key,
            gaussian_ll,
            lambda th: priors.log_prior(priors.Gaussian(), th),
            jnp.asarray(x),
            n,
            {"mu": jnp.zeros(())},
            step_size=eta,
            num_steps=steps,
            max_steps=50,
        )

    g = jax.jit(f)
    _, i1 = g(jax.random.key(0), 20, 1e-3, 30.0)
    _, i2 = g(jax.random.key(1), 10, 2e-3, 1e6)
    assert len(traces) == 1  # n, step size and steps are traced
    assert int(i1.num_steps) == 30 and not bool(i1.capped)
    assert int(i2.num_steps) == 50 and bool(i2.capped) and float(i2.requested_steps) == 1e6


def test_pytree_parameters_and_padding_ignored():
    # a two-leaf parameter pytree; padding rows hold garbage and must not change the result
    x_clean = _data(10, 16)
    x_dirty = x_clean.copy()
    x_dirty[10:] = 1e6

    def ll(theta, xi):
        return -0.5 * ((xi - theta["a"] - theta["b"][0]) / NOISE) ** 2

    def run(x):
        return sarah_ld.sample(
            jax.random.key(0),
            ll,
            lambda th: priors.log_prior(priors.Gaussian(), th),
            jnp.asarray(x),
            10,
            {"a": jnp.zeros(()), "b": jnp.zeros((1,))},
            step_size=1e-3,
            num_steps=200,
            max_steps=200,
        )[0]

    a, b = run(x_clean), run(x_dirty)
    assert jax.tree.structure(a) == jax.tree.structure({"a": 0, "b": 0})
    np.testing.assert_array_equal(np.asarray(a["a"]), np.asarray(b["a"]))
    assert np.isfinite(np.asarray(a["b"])).all()


@pytest.mark.parametrize("n,want", [(1, 1), (4, 2), (5, 3), (400, 20), (401, 21)])
def test_ceil_sqrt(n, want):
    assert int(sarah_ld._ceil_sqrt(jnp.asarray(n))) == want
