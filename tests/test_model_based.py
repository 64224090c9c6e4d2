"""The model-based agent on a second environment: the Pendulum's spec inverts its targets, the action box
reaches the planner (a torque in [-2, 2], not [-1, 1]), and a sampled model is planned in."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lapsrl_mjx.agents import model_based
from lapsrl_mjx.envs import pendulum_model
from lapsrl_mjx.experiments import pendulum
from lapsrl_mjx.planners import icem
from lapsrl_mjx.settings import build


def test_pendulum_targets_invert_to_the_next_state():
    rng = np.random.default_rng(0)
    s = jnp.asarray(rng.uniform([-3, -8], [3, 8], size=(20, 2)), jnp.float32)
    s_next = jnp.asarray(rng.uniform([-3, -8], [3, 8], size=(20, 2)), jnp.float32)
    y = jax.vmap(lambda a, b: pendulum_model.targets(a, jnp.zeros(1), b))(s, s_next)
    assert y.shape == (20, pendulum_model.OUT_DIM)
    back = jax.vmap(lambda a, t: pendulum_model.next_state(a, jnp.zeros(1), t))(s, y)
    np.testing.assert_allclose(np.asarray(back), np.asarray(s_next), atol=2e-5)


def test_the_action_box_comes_from_the_environment():
    with pytest.raises(ValueError, match="lengths"):
        icem.ICEMSettings().config((-1.0,), (1.0, 1.0))
    cfg = build(pendulum.Config, **pendulum.TINY)
    spec = pendulum.spec(cfg)
    planner = cfg.planner.config(spec.action_low, spec.action_high)
    assert planner.action_dim == 1
    np.testing.assert_array_equal(planner.low, [-2.0]) and np.testing.assert_array_equal(planner.high, [2.0])


def test_a_pendulum_episode_plans_torques_beyond_one_in_the_sampled_model():
    """Wide prior draws make a model in which large torques pay: the planner uses the box's +-2."""
    cfg = build(pendulum.Config, **{**pendulum.TINY, "episode_length": 20, "init_std": 1.0})
    carry = pendulum.init(jax.random.key(0), cfg)
    env = pendulum.environment()
    state0, _ = env.reset(jax.random.key(1), env.default_params())
    rows, rewards, _, error, _ = jax.jit(
        lambda k, th, s: model_based.act(k, th, env, s, cfg, pendulum.spec(cfg))
    )(jax.random.key(2), carry.theta, state0)
    torque = np.asarray(rows["x"][:, 3]) * pendulum_model.MAX_TORQUE  # the feature is u / 2
    assert np.all(np.abs(torque) <= 2.0 + 1e-6) and np.any(np.abs(torque) > 1.0)
    assert rewards.shape == (20,) and np.isfinite(float(error))
