"""PPO agent (CleanRL's settings): GAE, the clipped objective, the wrappers' running statistics, bad input."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lapsrl_mjx.agents import ppo

CFG = ppo.Config(num_steps=8, num_minibatches=2, update_epochs=2, hidden=8)


def test_gae_against_a_hand_computed_example():
    # 3 steps; obs_2 starts a new episode (dones[2] = 1: step 1 ended one); the rollout ends mid-episode
    rewards = jnp.asarray([1.0, 2.0, 3.0])
    values = jnp.asarray([0.5, 1.0, 1.5])
    dones = jnp.asarray([0.0, 0.0, 1.0])
    g, lam = 0.9, 0.8
    adv, ret = ppo.gae(rewards, values, dones, jnp.asarray(2.0), jnp.asarray(0.0), g, lam)
    d2 = 3.0 + 0.9 * 2.0 - 1.5  # bootstraps from next_value = 2.0: 3.3
    d1 = 2.0 - 1.0  # the episode ended at step 1: no bootstrap, no carry: 1.0
    d0 = 1.0 + 0.9 * 1.0 - 0.5  # 1.4
    a2, a1 = d2, d1
    a0 = d0 + 0.9 * 0.8 * a1  # 2.12
    np.testing.assert_allclose(np.asarray(adv), [a0, a1, a2], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(ret), [a0 + 0.5, a1 + 1.0, a2 + 1.5], rtol=1e-6)
    # next_done = 1 masks the bootstrap of the last step
    adv_done, _ = ppo.gae(rewards, values, dones, jnp.asarray(2.0), jnp.asarray(1.0), g, lam)
    np.testing.assert_allclose(float(adv_done[2]), 3.0 - 1.5, rtol=1e-6)


def test_clipped_surrogate():
    ratio = jnp.asarray([0.5, 1.1, 1.5, 0.5, 1.5])
    adv = jnp.asarray([1.0, 1.0, 1.0, -1.0, -1.0])
    # per row: max(-A r, -A clip(r, 0.8, 1.2))
    #   A>0, r=0.5: max(-0.5, -0.8) = -0.5 (no clip below for a gain)   A>0, r=1.1: -1.1
    #   A>0, r=1.5: max(-1.5, -1.2) = -1.2 (clipped)                    A<0, r=0.5: max(0.5, 0.8) = 0.8
    #   A<0, r=1.5: max(1.5, 1.2) = 1.5 (no clip above for a loss)
    expected = np.mean([-0.5, -1.1, -1.2, 0.8, 1.5])
    np.testing.assert_allclose(float(ppo.clipped_surrogate(ratio, adv, 0.2)), expected, rtol=1e-6)


def test_running_mean_std_matches_numpy():
    rng = np.random.default_rng(0)
    chunks = [rng.normal(3.0, 2.0, (n, 4)).astype(np.float32) for n in (1, 5, 1, 20, 3)]
    rms = ppo.rms_init((4,))
    for c in chunks:
        rms = ppo.rms_update(rms, jnp.asarray(c))
    data = np.concatenate(chunks)
    # the initial count 1e-4 (mean 0, var 1) weighs 1e-4 / 30 against the data
    np.testing.assert_allclose(np.asarray(rms.mean), data.mean(0), rtol=1e-4)
    np.testing.assert_allclose(np.asarray(rms.var), data.var(0), rtol=1e-4)
    np.testing.assert_allclose(float(rms.count), 30 + 1e-4, rtol=1e-6)
    obs = jnp.asarray([100.0, 3.0, -100.0, 4.0])
    norm = np.asarray(ppo.normalize_obs(rms, obs, CFG))
    want = np.clip((np.asarray(obs) - data.mean(0)) / np.sqrt(data.var(0) + 1e-8), -10, 10)
    np.testing.assert_allclose(norm, want, rtol=1e-3, atol=1e-4)
    assert norm[0] == 10.0 and norm[2] == -10.0


def test_reward_scale_uses_the_discounted_return_variance():
    rng = np.random.default_rng(1)
    rewards = rng.normal(-1.0, 0.5, 200).astype(np.float32)
    g, returns = 0.0, []
    rms = ppo.rms_init()
    for r in rewards:  # NormalizeReward: G <- gamma G + r, its running variance scales r
        g = 0.99 * g + r
        returns.append(g)
        rms = ppo.rms_update(rms, jnp.asarray([g], jnp.float32))
    var = np.var(np.asarray(returns, np.float64))
    np.testing.assert_allclose(float(rms.var), var, rtol=1e-3)
    scaled = float(ppo.scale_reward(rms, jnp.asarray(-3.0), CFG))
    np.testing.assert_allclose(scaled, -3.0 / np.sqrt(var + 1e-8), rtol=1e-3)
    assert float(ppo.scale_reward(rms, jnp.asarray(-1e6), CFG)) == -10.0


def test_learning_rate_anneals_to_zero_over_the_run():
    lrs = [float(ppo.learning_rate(jnp.asarray(i), 4, CFG)) for i in (1, 2, 3, 4)]
    np.testing.assert_allclose(lrs, [3e-4, 2.25e-4, 1.5e-4, 0.75e-4], rtol=1e-6)
    flat = dataclasses.replace(CFG, anneal_lr=False)
    assert float(ppo.learning_rate(jnp.asarray(4), 4, flat)) == pytest.approx(3e-4)


def test_update_moves_towards_advantageous_actions():
    state = ppo.init(jax.random.key(0), 3, 1, CFG)
    obs = jnp.tile(jax.random.normal(jax.random.key(1), (1, 3)), (8, 1))  # one state, two actions
    actions = jnp.tile(jnp.asarray([[0.5], [-0.5]]), (4, 1))
    logp = ppo.log_prob(state.params, obs, actions)
    v = ppo.value(state.params, obs)
    adv = jnp.tile(jnp.asarray([1.0, -1.0]), 4)  # +0.5 is good, -0.5 bad
    batch = ppo.Batch(obs, actions, logp, v, adv, v + adv)
    new, info = ppo.update(jax.random.key(2), state, batch, jnp.asarray(1e-2), CFG)
    gain = ppo.log_prob(new.params, obs, actions) - logp
    assert float(gain[0]) > float(gain[1])  # the good action gained more log-probability
    assert 0.0 <= float(info["clipfrac"]) <= 1.0


def test_initialisation_is_cleanrls_layer_init():
    state = ppo.init(jax.random.key(0), 10, 2, ppo.Config())
    w = np.asarray(state.params.actor[-1].w)  # [64, 2], orthogonal columns of norm 0.01
    np.testing.assert_allclose(w.T @ w, 1e-4 * np.eye(2), atol=1e-9)
    assert np.all(np.asarray(state.params.critic[0].b) == 0) and np.all(np.asarray(state.params.log_std) == 0)


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"num_minibatches": 3}, "must divide num_steps"),
        ({"clip_coef": -0.1}, "clip_coef: must be in"),
        ({"gae_lambda": 1.5}, "gae_lambda: must be in"),
    ],
)
def test_bad_settings_are_refused(bad, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(CFG, **bad)
