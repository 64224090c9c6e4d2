"""The bandit experiment: exact PSRL regret is sublinear; LaPSRL runs and learns."""

import dataclasses

import numpy as np

from lapsrl_mjx import runner, sweeps
from lapsrl_mjx.experiments import bandit
from lapsrl_mjx.settings import build


def _run(cfg, seeds, episodes):
    exp = bandit.EXPERIMENT
    return runner.run_variant(
        exp, cfg, seeds=seeds, base_seed=0, episodes=episodes, chunk=episodes, ckpt_dir=None
    )


def test_psrl_regret_is_sublinear():
    # 60 seeds, 40 episodes (800 pulls): regret per episode falls, so cumulative regret bends down.
    cfg = build(bandit.Config, agent="psrl", episodes=40)
    r = _run(cfg, 60, 40).metrics["regret"]
    first, last = r[:, :10].mean(), r[:, -10:].mean()
    assert last < 0.5 * first
    # at the start both arms are played about equally: regret per episode ~ pulls * gap / 2 = 1
    assert 0.5 < first < 1.5


def test_lapsrl_learns_and_reports_costs():
    # a gap of 0.5 (five reward sds over 20 pulls) so that 12 episodes suffice: the first episode's
    # sample is the prior's (a fair coin between the arms), after a few episodes the better arm wins
    sw = sweeps.load(
        "sweeps/bandit.toml", ["episodes=12", "max_steps=3000", "arm1_mean=0.5"], only=["lapsrl_bimodal"]
    )
    cfg = sw.variants["lapsrl_bimodal"]
    m = _run(cfg, 16, 12).metrics
    assert m["regret"].shape == (16, 12)
    assert np.isfinite(m["theta"]).all()
    better = m["arm"] == 1
    first, last = better[:, :2].mean(), better[:, -4:].mean()
    # 16 seeds: a share's s.e. is at most 0.5 / sqrt(32) = 0.09 (first) and 0.5 / 8 (last)
    assert last > 0.85 and last > first + 0.25, (first, last)
    regret = m["regret"]
    assert regret[:, -4:].mean() < 0.5 * regret[:, :2].mean()
    # gradient evaluations grow with the data (full gradients over n plus 2B per inner step)
    assert (m["grad_evals"][:, -1] > m["grad_evals"][:, 1]).all()
    assert m["langevin_steps"].max() <= 3000


def test_chained_and_prior_init_differ():
    base = build(bandit.Config, agent="lapsrl", episodes=3, max_steps=200)
    a = _run(base, 2, 3).metrics["theta"]
    b = _run(dataclasses.replace(base, init="prior"), 2, 3).metrics["theta"]
    assert not np.array_equal(a, b)


def test_likelihood_is_the_indexed_gaussian_and_its_gradient():
    # The likelihood uses theta . one_hot(arm) (a dense gradient, fast under vmap on the GPU); it must
    # equal the plain N(reward; theta[arm], sigma^2) log-density, gradient included.
    import jax
    import jax.numpy as jnp

    cfg = build(bandit.Config, agent="lapsrl", likelihood_std=0.5)
    ll = bandit.log_likelihood(cfg)
    theta = jnp.asarray([0.3, -1.2])
    for arm, reward in [(0, 0.7), (1, 0.1), (1, -2.0)]:
        x = {"arm": jnp.asarray(arm, jnp.int32), "reward": jnp.asarray(reward, jnp.float32)}
        want = -0.5 * ((reward - float(theta[arm])) / 0.5) ** 2 - np.log(0.5) - 0.5 * np.log(2 * np.pi)
        np.testing.assert_allclose(float(ll(theta, x)), want, rtol=1e-6)
        grad = np.asarray(jax.grad(ll)(theta, x))
        expect = np.zeros(2)
        expect[arm] = (reward - float(theta[arm])) / 0.25
        np.testing.assert_allclose(grad, expect, rtol=1e-5, atol=1e-7)
