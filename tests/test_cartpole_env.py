"""Cartpole against Gymnasium's CartPoleEnv (step by step) and a numpy port for continuous actions."""

import math

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lapsrl_mjx.envs.cartpole import Cartpole, CartpoleParams, CartpoleState, dynamics

# float32 (ours) vs float64 (Gymnasium) over one step from the same state.
RTOL, ATOL = 1e-5, 1e-5


def _random_states(rng, n):
    lo = np.array([-2.4, -3.0, -0.21, -3.0])
    return rng.uniform(lo, -lo, size=(n, 4))


def _numpy_step(s, a):
    """Tiny numpy port of the cart-pole equations with a continuous force (float64)."""
    gravity, masscart, masspole, length, tau = 9.8, 1.0, 0.1, 0.5, 0.02
    total_mass = masscart + masspole
    pml = masspole * length
    x, x_dot, th, th_dot = s
    force = 10.0 * np.clip(a, -1.0, 1.0)
    c, si = np.cos(th), np.sin(th)
    temp = (force + pml * th_dot**2 * si) / total_mass
    thacc = (gravity * si - c * temp) / (length * (4.0 / 3.0 - masspole * c**2 / total_mass))
    xacc = temp - pml * thacc * c / total_mass
    return np.array([x + tau * x_dot, x_dot + tau * xacc, th + tau * th_dot, th_dot + tau * thacc])


def test_params_match_gymnasium():
    ref = gymnasium.make("CartPole-v1").unwrapped
    p = CartpoleParams()
    assert (p.gravity, p.masscart, p.masspole, p.length, p.force_mag, p.tau, p.x_threshold) == (
        ref.gravity,
        ref.masscart,
        ref.masspole,
        ref.length,
        ref.force_mag,
        ref.tau,
        ref.x_threshold,
    )
    assert p.theta_threshold == ref.theta_threshold_radians
    assert ref.kinematics_integrator == "euler"


def test_dynamics_matches_gymnasium_discrete_actions():
    """From many random states, action +-1 equals Gymnasium's push right / left."""
    env = gymnasium.make("CartPole-v1").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    states = _random_states(rng, 200)
    actions = rng.integers(0, 2, size=200)
    params = CartpoleParams()
    ours = jax.jit(jax.vmap(dynamics, in_axes=(0, 0, None)))(
        jnp.asarray(states, jnp.float32), jnp.asarray(2.0 * actions - 1.0, jnp.float32)[:, None], params
    )
    env_obj = Cartpole()
    step = jax.jit(jax.vmap(env_obj.step, in_axes=(0, 0, None)))(
        CartpoleState(jnp.asarray(states, jnp.float32), jnp.zeros(200, jnp.int32)),
        jnp.asarray(2.0 * actions - 1.0, jnp.float32)[:, None],
        params,
    )
    for i in range(200):
        env.state = states[i].copy()
        env.steps_beyond_terminated = None
        obs, reward, terminated, truncated, _ = env.step(int(actions[i]))
        np.testing.assert_allclose(np.asarray(ours[i]), env.state, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(np.asarray(step.obs[i]), obs, rtol=RTOL, atol=ATOL)
        assert float(step.reward[i]) == reward == 1.0
        # skip flag comparisons within float32 rounding of a threshold
        margin = min(abs(abs(env.state[0]) - 2.4), abs(abs(env.state[2]) - env.theta_threshold_radians))
        if margin > 1e-5:
            assert bool(step.terminated[i]) == terminated
        assert not bool(step.truncated[i]) and not truncated


def test_rollout_matches_gymnasium_from_reset():
    """Episodes from Gymnasium's reset, stepping both from the reference state each step."""
    env = gymnasium.make("CartPole-v1").unwrapped
    params = CartpoleParams()
    f = jax.jit(dynamics)
    rng = np.random.default_rng(1)
    for ep in range(3):
        env.reset(seed=ep)
        for _ in range(60):
            s = env.state.copy()
            a = int(rng.integers(0, 2))
            _, _, terminated, _, _ = env.step(a)
            ours = f(jnp.asarray(s, jnp.float32), jnp.asarray([2.0 * a - 1.0], jnp.float32), params)
            np.testing.assert_allclose(np.asarray(ours), env.state, rtol=RTOL, atol=ATOL)
            if terminated:
                break


def test_intermediate_actions_match_numpy_port():
    rng = np.random.default_rng(2)
    states = _random_states(rng, 300)
    actions = rng.uniform(-1.5, 1.5, size=300)  # some out of range: clipped
    ours = jax.jit(jax.vmap(dynamics, in_axes=(0, 0, None)))(
        jnp.asarray(states, jnp.float32), jnp.asarray(actions, jnp.float32)[:, None], CartpoleParams()
    )
    ref = np.stack([_numpy_step(s, a) for s, a in zip(states, actions, strict=True)])
    np.testing.assert_allclose(np.asarray(ours), ref, rtol=RTOL, atol=ATOL)
    # also the numpy port agrees with Gymnasium at a = +-1 (so it is a faithful port)
    env = gymnasium.make("CartPole-v1").unwrapped
    env.reset(seed=0)
    for s in states[:20]:
        env.state = s.copy()
        env.step(1)
        np.testing.assert_allclose(_numpy_step(s, 1.0), env.state, rtol=1e-12, atol=1e-12)


def test_reset_termination_truncation():
    env = Cartpole(max_steps=200)
    params = env.default_params()
    keys = jax.random.split(jax.random.key(0), 500)
    states, obs = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    assert states.vector.shape == (500, 4) and obs.shape == (500, 4)
    assert float(jnp.max(jnp.abs(obs))) <= 0.05 and float(jnp.max(jnp.abs(obs))) > 0.04
    assert int(jnp.max(states.t)) == 0
    # time limit: step 200 from a safe state truncates, not terminates
    s = CartpoleState(jnp.zeros(4), jnp.asarray(199, jnp.int32))
    out = env.step(s, jnp.zeros(1), params)
    assert bool(out.truncated) and not bool(out.terminated) and int(out.state.t) == 200
    # termination at the time limit is termination, not truncation
    s = CartpoleState(jnp.array([2.39, 1.0, 0.0, 0.0]), jnp.asarray(199, jnp.int32))
    out = env.step(s, jnp.ones(1), params)
    assert bool(out.terminated) and not bool(out.truncated)
    # theta threshold
    th = 12 * 2 * math.pi / 360
    out = env.step(CartpoleState(jnp.array([0.0, 0.0, th, 1.0]), jnp.asarray(0)), jnp.zeros(1), params)
    assert bool(out.terminated)


@pytest.mark.parametrize("a", [1.0, -1.0])
def test_scan_episode_jit(a):
    """A constant push fails well before 200 steps; jit + scan work with fixed shapes."""
    env = Cartpole()
    params = env.default_params()

    def body(state, _):
        out = env.step(state, jnp.array([a]), params)
        return out.state, out.terminated

    state, _ = env.reset(jax.random.key(3), params)
    _, term = jax.jit(lambda s: jax.lax.scan(body, s, None, length=200))(state)
    assert bool(jnp.any(term)) and int(jnp.argmax(term)) < 60
