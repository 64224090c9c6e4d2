"""The sampler-accuracy metric ``posterior_z2``: its formula, and exact PSRL draws as its control."""

import jax.numpy as jnp
import numpy as np

from lapsrl_mjx import runner
from lapsrl_mjx.experiments import bandit
from lapsrl_mjx.experiments import cartpole as cp
from lapsrl_mjx.posteriors import blr, gaussian
from lapsrl_mjx.settings import build, update


def _run(exp, cfg, seeds, episodes):
    return runner.run_variant(
        exp, cfg, seeds=seeds, base_seed=0, episodes=episodes, chunk=episodes, ckpt_dir=None
    )


def test_mahalanobis_equals_the_dense_quadratic_form():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(30, 5)).astype(np.float32)
    Y = rng.normal(size=(30, 4)).astype(np.float32)
    post = blr.posterior(jnp.asarray(X), jnp.asarray(Y), 23, 0.5, 1.0)
    W = rng.normal(size=(4, 5)).astype(np.float32)
    # vec form: vec(W) ~ N(vec(M), I_q kron Lambda^-1), Lambda = I / s0^2 + X'X / sigma^2 over valid rows
    lam = np.eye(5) + X[:23].T.astype(np.float64) @ X[:23] / 0.25
    diff = W - np.asarray(post.mean, np.float64)
    want = sum(diff[j] @ lam @ diff[j] for j in range(4))
    np.testing.assert_allclose(float(blr.mahalanobis2(jnp.asarray(W), post)), want, rtol=1e-4)
    g = gaussian.Normal(jnp.asarray([0.5, -1.0]), jnp.asarray([0.1, 2.0]))
    np.testing.assert_allclose(float(gaussian.mahalanobis2(jnp.asarray([0.7, 1.0]), g)), 4.0 + 1.0, rtol=1e-6)


def test_bandit_psrl_draws_are_chi2_and_langevin_from_the_prior_is_not():
    # exact draws: z2 ~ chi^2_2 per seed and episode; 40 seeds x 10 episodes = 400 draws, mean 2 with
    # s.e. 2 / sqrt(400) = 0.1
    cfg = build(bandit.Config, agent="psrl", episodes=10)
    z = _run(bandit.EXPERIMENT, cfg, 40, 10).metrics["posterior_z2"]
    assert z.shape == (40, 10) and 1.6 < z.mean() < 2.4, z.mean()
    # a chain that takes no step from a far start: the played sample is the start, not the posterior
    far = update(cfg, agent="lapsrl", init="prior", prior_mean=3.0, max_steps=1)
    zf = _run(bandit.EXPERIMENT, far, 8, 10).metrics["posterior_z2"]
    assert zf[:, 5:].mean() > 10 * 2.0, zf.mean()
    # no exact posterior under the bimodal prior: no metric
    mix = update(cfg, agent="lapsrl", prior="mixture", max_steps=50)
    assert "posterior_z2" not in _run(bandit.EXPERIMENT, mix, 2, 2).metrics


def test_cartpole_psrl_draws_are_chi2_20():
    # 12 seeds x 4 episodes = 48 draws of chi^2_20: mean 20, s.e. sqrt(40 / 48) = 0.91
    cfg = build(cp.Config, agent="psrl", episodes=4, horizon=50)
    z = _run(cp.EXPERIMENT, cfg, 12, 4).metrics["posterior_z2"]
    assert z.shape == (12, 4) and 16.5 < z.mean() < 23.5, z.mean()
