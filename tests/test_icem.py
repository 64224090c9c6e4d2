"""iCEM on a linear system with quadratic cost against the finite-horizon Riccati (LQR) optimum.

The problem: two decoupled double integrators (dt 0.1), state [x, vx, y, vy], action [ax, ay],
reward -(x'Qx + u'Ru) on the NEXT state, from x0 = (1, 0, -0.5, 0). The action bounds +-1.5 do not
bind at the optimum (max |u*| = 1.18), so the unconstrained Riccati solution is the true optimum.
With the paper's settings (8 iterations, 48 sequences, 5 elites) one plan over horizon 15 (30
decision variables) came within 2.7-6.4% of the optimal cost over 20 seeds (beta 2); MPC over 25
steps within 5.9-8.8% of the optimal 25-step cost over 8 seeds. Doing nothing costs 113% more.
Tolerances below: 10% per plan, 12% for MPC.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lapsrl_mjx.planners import icem

DT = 0.1
A = np.array([[1, DT, 0, 0], [0, 1, 0, 0], [0, 0, 1, DT], [0, 0, 0, 1]], float)
B = np.array([[0, 0], [DT, 0], [0, 0], [0, DT]], float)
Q = np.diag([1.0, 0.1, 1.0, 0.1])
R = 0.5 * np.eye(2)
X0 = np.array([1.0, 0.0, -0.5, 0.0])


def riccati(horizon):
    """Finite-horizon LQR with stage cost x_{t+1}'Q x_{t+1} + u_t'R u_t: (P_0, gains K_0..K_{H-1})."""
    p = np.zeros((4, 4))
    gains = []
    for _ in range(horizon):
        s = Q + p
        k = np.linalg.solve(R + B.T @ s @ B, B.T @ s @ A)
        p = A.T @ s @ A - A.T @ s @ B @ k
        gains.append(k)
    return p, gains[::-1]


def batch_optimum(horizon):
    """The same optimum as one least-squares problem over the stacked actions (cross-check)."""
    n, m = 4, 2
    phi = np.zeros((horizon * n, n))  # x_{t+1} = phi_t x0 + gamma_t u
    gam = np.zeros((horizon * n, horizon * m))
    for t in range(horizon):
        phi[t * n : (t + 1) * n] = np.linalg.matrix_power(A, t + 1)
        for j in range(t + 1):
            gam[t * n : (t + 1) * n, j * m : (j + 1) * m] = np.linalg.matrix_power(A, t - j) @ B
    qb, rb = np.kron(np.eye(horizon), Q), np.kron(np.eye(horizon), R)
    u = -np.linalg.solve(gam.T @ qb @ gam + rb, gam.T @ qb @ phi @ X0)
    xs = phi @ X0 + gam @ u
    return xs @ qb @ xs + u @ rb @ u, u.reshape(horizon, m)


A_J, B_J, Q_J, R_J = (jnp.asarray(m, jnp.float32) for m in (A, B, Q, R))


def dynamics(s, a):
    return A_J @ s + B_J @ a


def reward(s, a, s_next):
    return -(s_next @ Q_J @ s_next + a @ R_J @ a)


CONFIG = icem.ICEMConfig(action_dim=2, horizon=15, beta=2.0, action_low=-1.5, action_high=1.5)


def test_reference_riccati_and_population_schedule():
    p0, gains = riccati(15)
    cost, u = batch_optimum(15)
    np.testing.assert_allclose(X0 @ p0 @ X0, cost, rtol=1e-10)
    np.testing.assert_allclose(-gains[0] @ X0, u[0], rtol=1e-8)
    assert np.abs(u).max() < 1.5  # the bounds do not bind
    # Paper settings under the reference schedule n_i = max(2E, int(n_{i-1} / 1.25)).
    assert CONFIG.population_sizes == (48, 38, 30, 24, 19, 15, 12, 10)
    assert CONFIG.num_reused == 1 and CONFIG.num_elites == 5


def test_single_plan_close_to_riccati_optimum():
    optimum = X0 @ riccati(CONFIG.horizon)[0] @ X0
    x0 = jnp.asarray(X0, jnp.float32)
    plan = jax.jit(jax.vmap(lambda k: icem.plan(k, icem.init(CONFIG), x0, dynamics, reward, CONFIG)))
    action, _, info = plan(jax.random.split(jax.random.key(0), 4))
    cost = -np.asarray(info["planned_return"])
    gap = (cost - optimum) / optimum
    assert np.all(gap > -1e-4), gap  # nothing beats the optimum (float32 slack)
    assert np.all(gap < 0.10), gap
    # The reported return is the executed plan's return, and its first action is the action.
    replay = jax.vmap(lambda p: icem.rollout_return(x0, p, dynamics, reward))(info["plan"])
    np.testing.assert_allclose(replay, info["planned_return"], rtol=1e-5)
    np.testing.assert_array_equal(action, info["plan"][:, 0])
    # Kept elites are re-evaluated to the same return: each iteration's best never decreases.
    assert np.all(np.diff(np.asarray(info["iteration_best_return"]), axis=1) >= 0)
    np.testing.assert_array_equal(info["iteration_best_return"][:, -1], info["planned_return"])


def test_mpc_close_to_optimal_closed_loop_cost():
    steps = 25
    optimum = X0 @ riccati(steps)[0] @ X0
    zero_action = sum(
        np.linalg.matrix_power(A, t + 1) @ X0 @ Q @ np.linalg.matrix_power(A, t + 1) @ X0
        for t in range(steps)
    )

    def episode(key):
        def body(carry, k):
            s, planner = carry
            a, planner, _ = icem.plan(k, planner, s, dynamics, reward, CONFIG)
            s_next = dynamics(s, a)
            return (s_next, planner), reward(s, a, s_next)

        carry = (jnp.asarray(X0, jnp.float32), icem.init(CONFIG))
        _, rewards = jax.lax.scan(body, carry, jax.random.split(key, steps))
        return -rewards.sum()

    cost = np.asarray(jax.jit(jax.vmap(episode))(jax.random.split(jax.random.key(1), 4)))
    gap = (cost - optimum) / optimum
    assert zero_action > 2.0 * optimum  # the test distinguishes planning from doing nothing
    assert np.all(gap > -1e-4) and np.all(gap < 0.12), gap


def test_actions_clipped_to_bounds():
    # Different bounds per dimension, far inside what the optimum from 10 * x0 would need.
    config = icem.ICEMConfig(
        action_dim=2,
        horizon=6,
        iterations=3,
        population=16,
        elites=4,
        action_low=(-0.3, -0.2),
        action_high=(0.3, 0.1),
    )
    x0 = jnp.asarray(10 * X0, jnp.float32)
    action, state, info = jax.jit(lambda k: icem.plan(k, icem.init(config), x0, dynamics, reward, config))(
        jax.random.key(2)
    )
    low, high = config.low, config.high
    for arr in (action, info["plan"], state.elites, state.mean):
        arr = np.asarray(arr)
        assert np.all(arr >= low - 1e-7) and np.all(arr <= high + 1e-7)
    samples = icem.sample_sequences(jax.random.key(3), state.mean, 10.0 * state.std, 64, config)
    assert np.all(np.asarray(samples) >= low) and np.all(np.asarray(samples) <= high)
    assert np.any(np.isclose(np.asarray(samples), low)) and np.any(np.isclose(np.asarray(samples), high))


def test_jit_vmap_two_seeds_pytree_state_and_warm_start():
    config = icem.ICEMConfig(
        action_dim=2, horizon=5, iterations=3, population=12, elites=3, keep_fraction=0.67
    )
    state0 = {"x": jnp.asarray(X0, jnp.float32), "t": jnp.asarray(0)}

    def dyn(s, a):
        return {"x": dynamics(s["x"], a), "t": s["t"] + 1}

    def rew(s, a, s_next):
        return reward(s["x"], a, s_next["x"])

    def two_steps(key):
        k1, k2 = jax.random.split(key)
        planner = icem.init(config)
        a1, planner1, _ = icem.plan(k1, planner, state0, dyn, rew, config)
        a2, planner2, info = icem.plan(k2, planner1, dyn(state0, a1), dyn, rew, config)
        return a1, a2, planner1, planner2, info

    a1, a2, p1, p2, info = jax.jit(jax.vmap(two_steps))(jax.random.split(jax.random.key(4), 2))
    assert a1.shape == (2, 2) and p2.elites.shape == (2, 3, 5, 2)
    assert np.all(np.isfinite(np.asarray(a2))) and np.all(np.isfinite(np.asarray(info["planned_return"])))
    assert not np.allclose(a1[0], a1[1])  # the seeds differ
    assert config.num_reused == 2 and bool(np.all(p1.has_elites))
    # Warm start: the shifted mean repeats its last entry; the std is reset.
    np.testing.assert_array_equal(p1.mean[:, -1], p1.mean[:, -2])
    np.testing.assert_allclose(p1.std, np.broadcast_to(config.init_std, p1.std.shape))


def test_config_validation():
    with pytest.raises(ValueError):
        icem.ICEMConfig(action_dim=1, horizon=1)
    with pytest.raises(ValueError):
        icem.ICEMConfig(action_dim=1, action_low=1.0, action_high=-1.0)
    assert hash(CONFIG) == hash(icem.ICEMConfig(action_dim=2, horizon=15, action_low=-1.5, action_high=1.5))
