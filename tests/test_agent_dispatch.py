"""The PSRL/LaPSRL dispatch (agents/posterior_sampling.py), LaPSRLConfig's explicit settings and their
validation by the sweep loader, and the non-finite fallback of ``langevin_sample``."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lapsrl_mjx import sweeps
from lapsrl_mjx.agents import lapsrl, posterior_sampling
from lapsrl_mjx.data import buffer
from lapsrl_mjx.experiments import bandit, cartpole

ROOT = Path(__file__).resolve().parents[1]
BANDIT = ROOT / "sweeps" / "bandit.toml"


def test_explicit_settings_parse_into_the_schedule():
    sw = sweeps.load(BANDIT, ["L=2.5", "fixed_steps=150", "eps=0.5"], only=["lapsrl_gaussian"])
    cfg = sw.variants["lapsrl_gaussian"]
    s = cfg.schedule()
    assert (s.L, s.fixed_steps, s.eps, s.log_term) == (2.5, 150, 0.5, 4.0)
    words = sweeps.load(BANDIT, ['L="alpha/n"', 'fixed_steps="schedule"', 'eps="algorithm2"', 'log_term="n"'])
    s = words.variants["lapsrl_gaussian"].schedule()
    assert (s.L, s.fixed_steps, s.eps, s.log_term) == (None, None, None, "n")
    # the paper's formula L = alpha / n against a number: the step size differs
    assert float(s(100, 2, 1)[0]) != float(cfg.schedule()(100, 2, 1)[0])
    opts = bandit.Config(epoch_length="sqrt_capacity", episodes=5, grad_block=64).sampler_options(100)
    assert opts == {"epoch_length": 10, "grad_block": 64, "unroll": 1}
    assert bandit.Config(episodes=5).sampler_options(100) == {
        "epoch_length": None,
        "grad_block": None,
        "unroll": 1,
    }
    assert bandit.Config(episodes=5, sampler_unroll=8).sampler_options(100)["unroll"] == 8


@pytest.mark.parametrize(
    "override,words",
    [
        ("L=0.0", "L"),  # the former sentinel zero
        ('L="alpha"', "alpha/n"),
        ("log_term=-1.0", "log_term"),
        ("log_term=true", "log_term"),
        ('eps="paper"', "algorithm2"),
        ("fixed_steps=0", "fixed_steps"),
        ("fixed_steps=1.5", "fixed_steps"),
        ('fixed_steps="formula"', "schedule"),
        ('epoch_length="sqrt"', "sqrt_capacity"),
        # settings the package no longer has: refused with what to do instead
        ('sampler_loop="flat"', "sampler_loop: removed: the sampler has one loop layout"),
        ("fused_difference=true", "fused_difference: removed"),
        ("grad_block=0", "grad_block"),
        ("sampler_unroll=0", "sampler_unroll"),
        ("sampler_unroll=65", "sampler_unroll"),
        ('sampler_unroll="auto"', "sampler_unroll"),
    ],
)
def test_bad_explicit_settings_are_refused_in_one_line(override, words):
    with pytest.raises(sweeps.SweepError) as err:
        sweeps.load(BANDIT, [override])
    msg = str(err.value)
    assert "\n" not in msg and words in msg and str(BANDIT) in msg


def test_an_unrolled_sampler_is_a_setting():
    assert sweeps.load(BANDIT, ["sampler_unroll=4"]).variants["lapsrl_gaussian"].sampler_unroll == 4


def test_python_construction_refuses_sentinels():
    with pytest.raises(ValueError, match="L: must be a number >= 1e-12 or one of 'alpha/n'"):
        bandit.Config(L=0.0)
    with pytest.raises(ValueError, match="fixed_steps"):
        cartpole.Config(fixed_steps=0)


def test_psrl_needs_the_conjugate_prior():
    with pytest.raises(sweeps.SweepError, match="conjugate prior"):
        sweeps.load(BANDIT, ['variants.psrl.prior="mixture"'])
    assert bandit.Config(agent="psrl", prior_mean=1.0).validate() is None  # the bandit's is conjugate
    msg = cartpole.Config(agent="psrl", prior_mean=1.0).validate()  # the BLR needs a zero mean
    assert msg is not None and "prior_mean" in msg
    assert cartpole.Config(agent="lapsrl", prior="mixture").validate() is None


def _tiny(count):
    data = buffer.init({"y": jnp.zeros((), jnp.float32)}, 8)
    return data._replace(data={"y": jnp.arange(8, dtype=jnp.float32)}, count=jnp.asarray(count, jnp.int32))


def test_dispatch_picks_the_branch_and_returns_one_metric_record():
    prev = jnp.asarray([0.5, -0.5], jnp.float32)

    def ll(th, x):
        return -0.5 * (x["y"] - th[0]) ** 2

    def exact(key, data):
        return jnp.full((2,), 7.0) + 0 * data.count

    kw = {"log_likelihood": ll, "exact": exact}
    cfg_p = bandit.Config(agent="psrl", episodes=2, max_steps=5)
    cfg_l = bandit.Config(agent="lapsrl", episodes=2, max_steps=5, fixed_steps=5)
    th_p, info_p = posterior_sampling.sample(jax.random.key(0), cfg_p, prev, _tiny(4), 1, **kw)
    th_l, info_l = posterior_sampling.sample(jax.random.key(0), cfg_l, prev, _tiny(4), 1, **kw)
    np.testing.assert_array_equal(np.asarray(th_p), 7.0)
    assert int(info_p["langevin_steps"]) == 0 and int(info_l["langevin_steps"]) == 5
    assert set(info_p) == set(info_l) == set(lapsrl.exact_info())
    assert not bool(info_l["nonfinite"]) and not np.allclose(np.asarray(th_l), np.asarray(prev))


def test_nonfinite_sample_is_flagged_and_the_previous_one_kept():
    prev = jnp.asarray([0.5, -0.5], jnp.float32)

    def ll(th, x):  # the gradient blows up to inf / nan within a few steps at this step size
        return jnp.exp(10.0 * th[0]) * x["y"]

    cfg = bandit.Config(agent="lapsrl", episodes=2, max_steps=50, fixed_steps=50, L=1e-3)
    th, info = lapsrl.langevin_sample(jax.random.key(0), prev, _tiny(4), 1, cfg, ll)
    assert bool(info["nonfinite"])
    np.testing.assert_array_equal(np.asarray(th), np.asarray(prev))


def test_every_lapsrl_experiment_reports_nonfinite():
    for mod, kw in ((bandit, {}), (cartpole, {"horizon": 5})):
        cfg = mod.Config(agent="lapsrl", episodes=2, max_steps=5, **kw)
        carry = jax.eval_shape(lambda k, c=cfg, m=mod: m.init(k, c), jax.random.key(0))
        _, metrics = jax.eval_shape(lambda c, cfg=cfg, m=mod: m.episode(c, cfg), carry)
        assert metrics["nonfinite"].dtype == jnp.bool_ and metrics["nonfinite"].shape == ()


def test_prior_when_empty_draws_from_the_prior_without_steps():
    cfg = bandit.Config(agent="lapsrl", episodes=2, max_steps=500, prior_mean=2.0, prior_std=0.5)
    prev = jnp.zeros((2,), jnp.float32)

    def one(key):
        return lapsrl.langevin_sample(
            key, prev, _tiny(0), 1, cfg, lambda th, x: -0.5 * th[0] ** 2, prior_when_empty=True
        )

    th, info = jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(1), 4000))
    assert int(info["langevin_steps"].max()) == 0
    th = np.asarray(th, np.float64)
    assert abs(th.mean() - 2.0) < 4 * 0.5 / np.sqrt(8000)
    assert abs(th.std() - 0.5) < 0.02
