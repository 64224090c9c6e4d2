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
from lapsrl_mjx.samplers import sampler_settings
from lapsrl_mjx.samplers.schedule import Schedule
from lapsrl_mjx.settings import build

ROOT = Path(__file__).resolve().parents[1]
BANDIT = ROOT / "sweeps" / "bandit.toml"


def test_explicit_settings_parse_into_the_schedule():
    sw = sweeps.load(BANDIT, ["L=2.5", "fixed_steps=150", "schedule.eps=0.5"], only=["lapsrl_gaussian"])
    s = sw.variants["lapsrl_gaussian"].schedule
    assert (s.L, s.fixed_steps, s.eps, s.log_term) == (2.5, 150, 0.5, 4.0)
    words = sweeps.load(
        BANDIT, ['L="alpha/n"', 'fixed_steps="algorithm3"', 'eps="algorithm2"', 'schedule.log_term="n"']
    )
    w = words.variants["lapsrl_gaussian"].schedule
    assert (w.L, w.fixed_steps, w.eps, w.log_term) == ("alpha/n", "algorithm3", "algorithm2", "n")
    # older files' word for the formula's step count reads as the new one
    assert (
        sweeps.load(BANDIT, ['fixed_steps="schedule"']).variants["psrl"].schedule.fixed_steps == "algorithm3"
    )
    # the paper's formula L = alpha / n against a number: the step size differs
    assert float(w(100, 2, 1)[0]) != float(s(100, 2, 1)[0])
    # a fixed step size replaces the formula's, the number of steps stays the formula's
    fixed = build(bandit.Config, step_size=1e-3).schedule
    eta, steps = fixed(100, 2, 1)
    assert float(eta) == pytest.approx(1e-3) and float(steps) == float(w(100, 2, 1)[1])
    opts = build(bandit.Config, epoch_length="sqrt_capacity", episodes=5).sampler.options(100, 2)
    # on the CPU one minibatch step per loop iteration; a small buffer's full gradient is one masked sum
    assert opts == {"max_steps": 20_000, "epoch_length": 10, "grad_block": None, "unroll": 1, "draws": "step"}
    assert build(bandit.Config, episodes=5).sampler.options(100, 2)["epoch_length"] is None


def test_the_sampler_chooses_its_gradient_blocks_and_unroll():
    # the bandit's and Cartpole's buffers: one masked sum; the Reacher's MLP over 5,000 rows: ten blocks
    ss = sampler_settings
    assert ss.gradient_blocks(2_000, 2) is None and ss.gradient_blocks(20_000, 20) is None
    assert ss.gradient_blocks(5_000, 18_180) == 500 and ss.gradient_blocks(5_001, 18_180) == 501
    assert ss.epoch_unroll() == ss.epoch_unroll("cpu") == 1  # the tests run on the CPU
    assert ss.epoch_unroll("gpu") == ss.ACCELERATOR_UNROLL > 1


def test_parts_as_sub_tables_dotted_keys_and_flat_names_build_the_same_config(tmp_path):
    nested = tmp_path / "nested.toml"
    nested.write_text(
        'experiment = "bandit"\nepisodes = 4\n[config.sampler]\nmax_steps = 30\n'
        '[variants.a]\nagent = "lapsrl"\n[variants.a.schedule]\nalpha_per_n = 2.0\n'
        '[variants.a.prior]\nkind = "mixture"\nweight = 0.25\n'
    )
    flat = tmp_path / "flat.toml"
    flat.write_text(
        'experiment = "bandit"\nepisodes = 4\n[config]\nmax_steps = 30\n'
        '[variants.a]\nagent = "lapsrl"\nalpha_per_n = 2\nprior = "mixture"\nmixture_weight = 0.25\n'
    )
    a, b = (sweeps.load(f).variants["a"] for f in (nested, flat))
    assert a == b
    assert (a.schedule.alpha_per_n, a.prior.kind, a.prior.weight, a.sampler.max_steps) == (
        2.0,
        "mixture",
        0.25,
        30,
    )
    assert a.prior.std1 == 0.5  # the bandit's own default for its mixture, not the part's
    # the command line, in any of the three forms, wins over the file
    for key in ("alpha_per_n", "schedule.alpha_per_n", "a.schedule.alpha_per_n", "variants.a.alpha_per_n"):
        assert sweeps.load(nested, [f"{key}=7"]).variants["a"].schedule.alpha_per_n == 7.0
    with pytest.raises(sweeps.SweepError, match=r"variants\.a\.schedule\.nope: unknown key"):
        sweeps.load(nested, ["a.schedule.nope=1"])
    with pytest.raises(sweeps.SweepError, match=r"variants\.a\.nope: unknown key") as err:
        sweeps.load(nested, ["a.nope=1"])
    # the known keys by their dotted paths, without the one the runner fills from the top level
    assert "schedule.alpha_per_n" in str(err.value) and "episodes" not in str(err.value)
    with pytest.raises(sweeps.SweepError, match=r"variants\.a\.schedule: expected a table"):
        sweeps.load(nested, ["a.schedule=3"])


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
        ('fixed_steps="formula"', "algorithm3"),
        ('epoch_length="sqrt"', "sqrt_capacity"),
        # settings the package no longer has: refused with what to do instead
        ('sampler_loop="flat"', "sampler_loop: removed: the sampler has one loop layout"),
        ("fused_difference=true", "fused_difference: removed"),
        ("grad_block=500", "grad_block: removed: the sampler chooses its gradient blocks"),
        ("sampler_unroll=8", "sampler_unroll: removed: the sampler chooses its loop's unroll"),
        ("sampler.unroll=8", "sampler.unroll: removed: the sampler chooses"),
        ('variants.psrl.init="x"', "variants.psrl.init"),
    ],
)
def test_bad_explicit_settings_are_refused_in_one_line(override, words):
    with pytest.raises(sweeps.SweepError) as err:
        sweeps.load(BANDIT, [override])
    msg = str(err.value)
    assert "\n" not in msg and words in msg and str(BANDIT) in msg


def test_python_construction_refuses_sentinels():
    with pytest.raises(ValueError, match="schedule.L: must be in .* or one of 'alpha/n'"):
        build(bandit.Config, L=0.0)
    with pytest.raises(ValueError, match="schedule.fixed_steps"):
        build(cartpole.Config, fixed_steps=0)
    # the part refuses the same values when built in code, with the same one validator
    with pytest.raises(ValueError, match="L: must be in"):
        Schedule(L=0.0)
    with pytest.raises(ValueError, match="fixed_steps: must be in"):
        Schedule(fixed_steps=0)
    with pytest.raises(ValueError, match="expected a Schedule"):
        bandit.Config(schedule={"L": 1.0})


def test_psrl_needs_the_conjugate_prior():
    with pytest.raises(sweeps.SweepError, match="conjugate prior"):
        sweeps.load(BANDIT, ['variants.psrl.prior="mixture"'])
    assert build(bandit.Config, agent="psrl", prior_mean=1.0).validate() is None  # the bandit's is conjugate
    with pytest.raises(ValueError, match="prior.mean = 0"):  # the BLR needs a zero mean
        build(cartpole.Config, agent="psrl", prior_mean=1.0)
    assert build(cartpole.Config, agent="lapsrl", prior="mixture").validate() is None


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
    cfg_p = build(bandit.Config, agent="psrl", episodes=2, max_steps=5)
    cfg_l = build(bandit.Config, agent="lapsrl", episodes=2, max_steps=5, fixed_steps=5)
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

    cfg = build(bandit.Config, agent="lapsrl", episodes=2, max_steps=50, fixed_steps=50, L=1e-3)
    th, info = lapsrl.langevin_sample(jax.random.key(0), prev, _tiny(4), 1, cfg, ll)
    assert bool(info["nonfinite"])
    np.testing.assert_array_equal(np.asarray(th), np.asarray(prev))


def test_every_lapsrl_experiment_reports_nonfinite():
    for mod, kw in ((bandit, {}), (cartpole, {"horizon": 5})):
        cfg = build(mod.Config, agent="lapsrl", episodes=2, max_steps=5, **kw)
        carry = jax.eval_shape(lambda k, c=cfg, m=mod: m.init(k, c), jax.random.key(0))
        _, metrics = jax.eval_shape(lambda c, cfg=cfg, m=mod: m.episode(c, cfg), carry)
        assert metrics["nonfinite"].dtype == jnp.bool_ and metrics["nonfinite"].shape == ()


def test_prior_when_empty_draws_from_the_prior_without_steps():
    cfg = build(bandit.Config, agent="lapsrl", episodes=2, max_steps=500, prior_mean=2.0, prior_std=0.5)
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
