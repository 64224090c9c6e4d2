"""TD3 and PPO experiments: learning on the point mass, vmap = single seeds, resume, sweeps, MJX smoke.

Learning, vmap and resume run on the 1-d point mass (``envs/point_mass.py``) with small networks; the
MJX Reacher runs in tests/test_contract.py (the experiments' TINY settings).
"""

import dataclasses
import functools
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import ROOT

from lapsrl_mjx import runner, sweeps
from lapsrl_mjx.envs.point_mass import PointMass
from lapsrl_mjx.experiments import reacher, reacher_common, reacher_ppo, reacher_rl, reacher_td3
from lapsrl_mjx.settings import build

TD3_CFG = reacher_td3.Config(
    env="point_mass", episodes=30, hidden=32, batch_size=32, buffer_size=2000, learning_starts=250
)
PPO_CFG = reacher_ppo.Config(
    env="point_mass",
    episodes=12,
    hidden=16,
    num_steps=256,
    num_minibatches=4,
    update_epochs=4,
    learning_rate=3e-3,
)
BASE_SEED = 7


@functools.cache
def _run(exp_name, ckpt_dir=None, **kw):
    exp, cfg = {"td3": (reacher_td3.EXPERIMENT, TD3_CFG), "ppo": (reacher_ppo.EXPERIMENT, PPO_CFG)}[exp_name]
    chunk = cfg.episodes // 2
    return runner.run_variant(
        exp, cfg, seeds=2, base_seed=BASE_SEED, episodes=cfg.episodes, chunk=chunk, ckpt_dir=ckpt_dir, **kw
    )


@functools.lru_cache(maxsize=1)
def _random_policy_return() -> float:
    """Mean return of uniformly random actions on the point mass (400 episodes)."""
    env, params = PointMass(), PointMass.default_params()

    def one(key):
        k_reset, k_act = jax.random.split(key)
        state, _ = env.reset(k_reset, params)
        actions = jax.random.uniform(k_act, (50, 1), minval=-1.0, maxval=1.0)
        _, rewards = jax.lax.scan(
            lambda s, a: (env.step(s, a, params).state, env.step(s, a, params).reward), state, actions
        )
        return rewards.sum()

    return float(jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(0), 400)).mean())


@pytest.mark.parametrize("name", ["td3", "ppo"])
def test_learns_the_point_mass(name):
    returns = reacher_rl.per_episode(_run(name).metrics)  # [2 seeds, episodes]
    random_return = _random_policy_return()  # -21.8
    final = returns[:, -10:].mean(1)
    # each seed's last 10 episodes beat the random policy's mean return by at least 12 (measured on
    # the CPU: TD3 -1.4 to -2.4 after 30 episodes, PPO -4.8 to -7.5 after 12 iterations of 256 steps)
    assert -25 < random_return < -18
    assert np.all(final > random_return + 12), (final, random_return)


@pytest.mark.parametrize("name", ["td3", "ppo"])
def test_vmap_over_two_seeds_equals_two_single_seed_runs(name):
    exp, cfg = {"td3": (reacher_td3.EXPERIMENT, TD3_CFG), "ppo": (reacher_ppo.EXPERIMENT, PPO_CFG)}[name]
    vmapped = _run(name).metrics
    n = cfg.episodes // 2

    @jax.jit
    def single(key):
        carry = exp.init(key, cfg)
        return jax.lax.scan(lambda c, _: exp.episode(c, cfg), carry, None, length=n)[1]

    for i in range(2):
        one = single(jax.random.fold_in(jax.random.key(BASE_SEED), i))
        for k in ("episode_return", "episode_done"):
            np.testing.assert_allclose(np.asarray(one[k]), vmapped[k][i, :n], rtol=1e-4, atol=1e-4, err_msg=k)


@pytest.mark.parametrize("name", ["td3", "ppo"])
def test_checkpoint_resume_mid_run_is_bit_identical(name, tmp_path):
    ref = _run(name).metrics
    part = _run(name, tmp_path, stop_after_chunks=1)
    assert 0 < part.metrics["episode_return"].shape[1] < ref["episode_return"].shape[1]
    resumed = _run(name, tmp_path, resume=True)
    assert resumed.resumed_from == part.metrics["episode_return"].shape[1]
    assert resumed.metrics.keys() == ref.keys()
    for k in ref:
        np.testing.assert_array_equal(resumed.metrics[k], ref[k], err_msg=k)


def test_td3_updates_start_after_learning_starts_and_the_actor_every_second_step():
    cfg = dataclasses.replace(TD3_CFG, learning_starts=10)
    carry = reacher_td3.init(jax.random.key(0), cfg)
    carry, _ = jax.jit(lambda c: reacher_td3.episode(c, cfg))(carry)
    # global steps 0..49: critic updates on steps 11..49, the actor and targets on the even ones 12..48
    assert int(carry.agent.critic_opt[0].count) == 39
    assert int(carry.agent.actor_opt[0].count) == 19
    assert int(carry.step) == 50 and int(carry.buffer.count) == 50
    # the last stored row is the time-limit step: its next_obs is that step's (final) observation
    # and it is stored as not terminated, so its target bootstraps
    assert float(carry.buffer.data.terminated[49]) == 0.0
    x49 = float(carry.buffer.data.obs[49, 0]) + 0.1 * float(jnp.clip(carry.buffer.data.action[49, 0], -1, 1))
    np.testing.assert_allclose(float(carry.buffer.data.next_obs[49, 0]), x49, rtol=1e-5, atol=1e-6)


def test_ppo_records_every_episode_that_ends_in_a_rollout():
    m = _run("ppo").metrics
    ended = m["episodes_ended"]  # 256 steps a rollout: 5 or 6 episodes of 50 steps end in each
    assert set(np.unique(ended)) <= {5, 6}
    np.testing.assert_array_equal(ended.sum(1), [(12 * 256) // 50] * 2)
    assert np.all(m["episode_done"].sum(-1) == ended)
    np.testing.assert_allclose(
        m["learning_rate"][0], PPO_CFG.learning_rate * (1 - np.arange(12) / 12), rtol=1e-6
    )


def test_oracle_return_default_is_the_oracle_runs_figure():
    # the package holds the figure once, as a constant (it never reads a results file); it is the
    # oracle run's, and every Reacher agent's regret refers to it
    want = reacher_common.ORACLE_MEAN_RETURN
    assert reacher_td3.Config().oracle_mean_return == reacher_ppo.Config().oracle_mean_return == want
    assert reacher.Config().oracle_mean_return == want
    text = (ROOT / "docs/results/reacher_oracle/icem_summary.json").read_text()
    assert json.loads(text)["summary"]["oracle return"] == want
    # results folders written with the old name read back the same setting
    assert build(reacher_ppo.Config, lenient=True, oracle_return=-3.0).oracle_mean_return == -3.0


def test_summary_and_panels_turn_iterations_into_episodes():
    m = {
        "episode_return": np.asarray([[[-5.0, -4.0, 0.0], [-3.0, 0.0, 0.0]]] * 2),
        "episode_done": np.asarray([[[True, True, False], [True, False, False]]] * 2),
    }
    np.testing.assert_array_equal(reacher_rl.per_episode(m), [[-5.0, -4.0, -3.0]] * 2)
    cfg = dataclasses.replace(PPO_CFG, oracle_mean_return=-1.0)
    panels = reacher_ppo.panels(m, cfg)
    np.testing.assert_array_equal(panels[1].values, [[4.0, 3.0, 2.0]] * 2)
    np.testing.assert_array_equal(panels[2].values, [[4.0, 7.0, 9.0]] * 2)
    s = reacher_ppo.summary(m, cfg)
    assert s["episodes"] == 3 and s["env steps per seed"] == 2 * 256
    assert s["return (last 100 episodes)"] == pytest.approx(-4.0)


@pytest.mark.parametrize(
    "sweep, override, message",
    [
        ("reacher_td3", "buffer_size=-1", "buffer_size: must be in"),
        ("reacher_td3", "batch_size=2000000", "larger than buffer_size"),
        ("reacher_td3", "policy_delay=0", "policy_delay: must be in"),
        ("reacher_td3", "policy_delay=3", "must divide the episode length"),
        ("reacher_td3", 'env="cartpole"', "must be one of"),
        ("reacher_ppo", "num_minibatches=3", "must divide num_steps"),
        ("reacher_ppo", "gae_lambda=2.0", "gae_lambda: must be in"),
        # the envs' action box is fixed by the env: no setting of the run
        ("reacher_td3", "action_low=-2.0", "action_low: unknown key"),
    ],
)
def test_bad_sweep_settings_are_refused(sweep, override, message):
    with pytest.raises(sweeps.SweepError, match=message):
        sweeps.load(ROOT / f"sweeps/{sweep}.toml", [override])


def test_sweeps_hold_cleanrls_settings():
    t = sweeps.load(ROOT / "sweeps/reacher_td3.toml").variants["td3"]
    assert (t.hidden, t.learning_rate, t.buffer_size, t.batch_size, t.gamma, t.tau) == (
        256,
        3e-4,
        1_000_000,
        256,
        0.99,
        0.005,
    )
    assert (t.exploration_noise, t.policy_noise, t.noise_clip, t.policy_delay, t.learning_starts) == (
        0.1,
        0.2,
        0.5,
        2,
        25_000,
    )
    p = sweeps.load(ROOT / "sweeps/reacher_ppo.toml").variants["ppo"]
    assert (p.hidden, p.num_steps, p.update_epochs, p.num_minibatches, p.learning_rate, p.anneal_lr) == (
        64,
        2048,
        10,
        32,
        3e-4,
        True,
    )
    assert (p.gamma, p.gae_lambda, p.clip_coef, p.clip_vloss, p.ent_coef, p.vf_coef, p.max_grad_norm) == (
        0.99,
        0.95,
        0.2,
        True,
        0.0,
        0.5,
        0.5,
    )
    assert p.episodes * p.num_steps >= 7000 * 50
