"""Pendulum against Gymnasium's Pendulum-v1 itself: step by step from random states, and its time limit."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx.envs.pendulum import Pendulum, PendulumParams, PendulumState, angle_normalize

# float32 (ours) against float64 (Gymnasium's state) over one step from the same state
RTOL, ATOL = 1e-5, 1e-5


def _gym():
    return gymnasium.make("Pendulum-v1")


def test_params_match_gymnasium():
    ref = _gym().unwrapped
    p = PendulumParams()
    assert (p.gravity, p.mass, p.length, p.dt, p.max_speed, p.max_torque) == (
        ref.g,
        ref.m,
        ref.l,
        ref.dt,
        ref.max_speed,
        ref.max_torque,
    )
    assert (
        float(ref.action_space.high[0]) == p.max_torque and Pendulum().action_dim == ref.action_space.shape[0]
    )
    assert Pendulum().obs_dim == ref.observation_space.shape[0]


def test_step_matches_gymnasium_from_random_states():
    """Angles beyond +-pi, speeds at the clip, torques beyond +-2: obs, reward and state agree."""
    env = _gym()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n = 300
    states = np.stack([rng.uniform(-3 * np.pi, 3 * np.pi, n), rng.uniform(-8.0, 8.0, n)], axis=1)
    actions = rng.uniform(-4.0, 4.0, size=(n, 1))
    ours = Pendulum()
    params = ours.default_params()
    step = jax.jit(jax.vmap(lambda s, a: ours.step(PendulumState(s, jnp.zeros((), jnp.int32)), a, params)))
    out = step(jnp.asarray(states, jnp.float32), jnp.asarray(actions, jnp.float32))
    for i in range(n):
        env.unwrapped.state = states[i].copy()
        obs, rew, terminated, truncated, _ = env.step(actions[i].astype(np.float32))
        np.testing.assert_allclose(np.asarray(out.obs[i]), obs, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(float(out.reward[i]), rew, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(np.asarray(out.state.vector[i]), env.unwrapped.state, rtol=RTOL, atol=ATOL)
        assert not terminated and not bool(out.terminated[i])
    # the clips matter on these states: some speeds hit 8, some torques were beyond 2
    assert np.any(np.abs(np.asarray(out.state.vector[:, 1])) == 8.0)


def test_time_limit_and_a_whole_episode_match_gymnasium():
    """200 steps from Gymnasium's own reset state: truncated on step 200 only, returns agree."""
    env = _gym()
    env.reset(seed=3)
    ours = Pendulum()
    params = ours.default_params()
    state = PendulumState(jnp.asarray(env.unwrapped.state, jnp.float32), jnp.zeros((), jnp.int32))
    rng = np.random.default_rng(1)
    step = jax.jit(lambda s, a: ours.step(s, a, params))
    ret_ours, ret_ref = 0.0, 0.0
    for t in range(200):
        a = rng.uniform(-2.0, 2.0, size=(1,)).astype(np.float32)
        # each step from the reference state, so float32 rounding cannot build up through the swing
        state = PendulumState(jnp.asarray(env.unwrapped.state, jnp.float32), state.t)
        out = step(state, jnp.asarray(a))
        obs, rew, terminated, truncated, _ = env.step(a)
        np.testing.assert_allclose(np.asarray(out.obs), obs, rtol=RTOL, atol=ATOL)
        ret_ours += float(out.reward)
        ret_ref += rew
        assert bool(out.truncated) == truncated == (t == 199), t
        assert not bool(out.terminated) and not terminated
        state = out.state
    np.testing.assert_allclose(ret_ours, ret_ref, rtol=1e-4)


def test_reset_draws_gymnasium_s_box_and_the_observation_of_its_state():
    ours = Pendulum()
    params = ours.default_params()
    keys = jax.random.split(jax.random.key(0), 2000)
    states, obs = jax.vmap(lambda k: ours.reset(k, params))(keys)
    v = np.asarray(states.vector)
    assert np.all(np.abs(v[:, 0]) <= np.pi) and np.all(np.abs(v[:, 1]) <= 1.0)
    # uniform over the box: both ends reached, mean near zero
    assert v[:, 0].max() > 3.0 and v[:, 0].min() < -3.0 and abs(v[:, 0].mean()) < 0.15
    np.testing.assert_allclose(
        np.asarray(obs), np.stack([np.cos(v[:, 0]), np.sin(v[:, 0]), v[:, 1]], 1), atol=1e-6
    )
    assert np.all(np.asarray(states.t) == 0)


def test_angle_normalize_matches_gymnasium():
    from gymnasium.envs.classic_control.pendulum import angle_normalize as ref

    x = np.linspace(-10, 10, 1001)
    np.testing.assert_allclose(np.asarray(angle_normalize(jnp.asarray(x, jnp.float32))), ref(x), atol=2e-6)
