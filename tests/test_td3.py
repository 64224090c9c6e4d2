"""TD3 agent (CleanRL's settings): target at truncation, delayed updates, Polyak, clipped noise, bad input."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lapsrl_mjx.agents import td3
from lapsrl_mjx.models.mlp import Dense

CFG = td3.Config(hidden=4, batch_size=2, buffer_size=10)


def _linear_critic(offset):
    """``Q(obs, a) = relu(obs[0]) + offset`` for 1-d obs and action, hidden width 2."""
    return (
        Dense(jnp.asarray([[1.0, 0.0], [0.0, 0.0]]), jnp.zeros(2)),
        Dense(jnp.eye(2), jnp.zeros(2)),
        Dense(jnp.asarray([[1.0], [0.0]]), jnp.asarray([offset])),
    )


def test_target_bootstraps_from_the_final_observation_at_truncation():
    state = td3.init(jax.random.key(0), 1, 1, dataclasses.replace(CFG, hidden=2))
    state = state._replace(critic_target=(_linear_critic(0.5), _linear_critic(0.0)))
    # A transition at the time limit: next_obs is the final observation (0.7), not the reset one;
    # it is truncated, not terminated, so terminated = 0 and the target bootstraps from it.
    batch = td3.Transition(
        obs=jnp.asarray([[0.1], [0.1]]),
        action=jnp.asarray([[0.3], [0.3]]),
        reward=jnp.asarray([-2.0, -2.0]),
        next_obs=jnp.asarray([[0.7], [0.7]]),
        terminated=jnp.asarray([0.0, 1.0]),
    )
    y = td3.target_values(jax.random.key(1), state, batch, CFG)
    # min(0.7 + 0.5, 0.7) = 0.7 whatever the smoothed target action; a true termination masks it
    np.testing.assert_allclose(np.asarray(y), [-2.0 + 0.99 * 0.7, -2.0], rtol=1e-6)


def _adam_count(opt_state):
    return int(opt_state[0].count)


def _batch(key, n=2):
    k1, k2, k3 = jax.random.split(key, 3)
    return td3.Transition(
        jax.random.normal(k1, (n, 3)),
        jax.random.uniform(k2, (n, 2), minval=-1, maxval=1),
        jax.random.normal(k3, (n,)),
        jax.random.normal(k1, (n, 3)) * 0.5,
        jnp.zeros(n),
    )


def test_delayed_actor_and_target_updates_and_polyak():
    cfg = dataclasses.replace(CFG, tau=0.25)
    state = td3.init(jax.random.key(0), 3, 2, cfg)
    # targets are copies at the start
    for a, b in zip(jax.tree.leaves(state.critic), jax.tree.leaves(state.critic_target), strict=True):
        np.testing.assert_array_equal(a, b)
    batch = _batch(jax.random.key(1))
    update = jax.jit(lambda k, s, p: td3.update(k, s, batch, p, cfg))  # one program, lax.cond inside
    s1, info = update(jax.random.key(2), state, jnp.asarray(False))
    assert _adam_count(s1.critic_opt) == 1 and _adam_count(s1.actor_opt) == 0
    for name in ("actor", "actor_target", "critic_target"):
        for a, b in zip(
            jax.tree.leaves(getattr(s1, name)), jax.tree.leaves(getattr(state, name)), strict=True
        ):
            np.testing.assert_array_equal(a, b, err_msg=name)
    assert float(info["actor_loss"]) == 0.0
    s2, _ = update(jax.random.key(3), s1, jnp.asarray(True))
    assert _adam_count(s2.critic_opt) == 2 and _adam_count(s2.actor_opt) == 1
    assert not np.array_equal(s2.actor[0].w, s1.actor[0].w)
    # Polyak with tau = 0.25 towards the networks just updated
    for t_new, t_old, p in zip(
        jax.tree.leaves(s2.critic_target),
        jax.tree.leaves(s1.critic_target),
        jax.tree.leaves(s2.critic),
        strict=True,
    ):
        np.testing.assert_allclose(
            t_new, 0.75 * np.asarray(t_old) + 0.25 * np.asarray(p), rtol=1e-6, atol=1e-7
        )
    for t_new, t_old, p in zip(
        jax.tree.leaves(s2.actor_target),
        jax.tree.leaves(s1.actor_target),
        jax.tree.leaves(s2.actor),
        strict=True,
    ):
        np.testing.assert_allclose(
            t_new, 0.75 * np.asarray(t_old) + 0.25 * np.asarray(p), rtol=1e-6, atol=1e-7
        )
    # the critic step is Adam's first step: every moved weight moved by about lr
    moved = np.abs(np.asarray(s1.critic[0][0].w) - np.asarray(state.critic[0][0].w))
    assert np.all(moved < 1.01 * cfg.learning_rate) and moved.max() > 0.9 * cfg.learning_rate


def test_exploration_noise_is_clipped_to_the_action_box():
    cfg = dataclasses.replace(CFG, exploration_noise=50.0, action_low=-0.5, action_high=2.0)
    state = td3.init(jax.random.key(0), 3, 2, cfg)
    obs = jnp.ones(3)
    acts = jax.vmap(lambda k: td3.explore(k, state, obs, cfg))(jax.random.split(jax.random.key(1), 500))
    acts = np.asarray(acts)
    assert acts.min() == -0.5 and acts.max() == 2.0  # noise this large hits both bounds, never beyond
    mean = np.asarray(td3.policy(state.actor, obs, cfg))
    assert np.all((mean > -0.5) & (mean < 2.0))  # tanh rescaled to the box
    rand = jax.vmap(lambda k: td3.random_action(k, 2, cfg))(jax.random.split(jax.random.key(2), 500))
    assert float(rand.min()) >= -0.5 and float(rand.max()) <= 2.0


def test_critic_loss_falls_on_a_fixed_batch():
    cfg = dataclasses.replace(CFG, hidden=16, batch_size=8, learning_rate=1e-2)
    state = td3.init(jax.random.key(0), 3, 2, cfg)
    batch = _batch(jax.random.key(1), 8)
    step = jax.jit(lambda k, s: td3.critic_update(k, s, batch._replace(terminated=jnp.ones(8)), cfg))
    losses = []
    for i in range(60):
        state, info = step(jax.random.key(i), state)
        losses.append(float(info["critic_loss"]))
    assert losses[-1] < 0.1 * losses[0]  # terminated targets are the rewards: a plain regression


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"buffer_size": -1}, "buffer_size: must be in"),
        ({"batch_size": 11}, "larger than buffer_size"),
        ({"policy_delay": 0}, "policy_delay: must be in"),
        ({"tau": 1.5}, "tau: must be in"),
    ],
)
def test_bad_settings_are_refused(bad, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(CFG, **bad)
