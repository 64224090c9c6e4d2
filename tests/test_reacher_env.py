"""MJX Reacher against Gymnasium's Reacher-v5 (C MuJoCo, float64), plus contract tests.

Tolerances (float32 MJX vs float64 MuJoCo; measured on this CPU, see ``docs/experiments.md``,
"Reacher env"):

Both use ``|x - ref| <= atol (1 + scale) + rtol |ref|`` per observation entry, ``scale`` being the
entry's largest |ref| over the episode (qvel swings through +-40 rad/s, so a velocity near 0 still
carries rounding errors of order eps * 40).

* Per step from the reference state (Gymnasium's qpos, qvel, warm start), every step including
  those where joint1 sits in or hits its limit at 20-40 rad/s: ``atol = 1e-6, rtol = 1e-5``.
  Rounding the reference state to float32 alone moves C MuJoCo's next state by up to 2e-6 (6e-8
  relative); the measured MJX error is at most 1.9e-6 absolute (0.4 float32 eps of the 40 rad/s
  scale), so the bound (>= 4e-5 on the velocities) leaves a >20x margin while it stays far below
  physical differences: MJX with the solver warm start on (MuJoCo's default) is off by 3.3e-3
  rad/s at the limit with 1 iteration (1.7e-3 with 100) and fails it, and ignoring the fingertip
  lag (below) moves entries 8-9 by up to 2e-3 m.
* Whole episodes run freely from the same initial state: ``atol = rtol = 1e-5`` (measured 1.2e-5
  on qvel of scale ~40 rad/s after 50 steps with the limit engaged twice, a ~35x margin).
"""

from __future__ import annotations

import gymnasium as gym  # a test dependency: a missing one must fail, not skip
import jax
import jax.extend
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from lapsrl_mjx.envs.reacher import XML_PATH, Reacher

T = 50  # Reacher-v5's episode length
LIMIT = 3.0


# ----------------------------------------------------------------------------- references
def _actions(kind: str) -> np.ndarray:
    if kind == "random":
        return np.random.default_rng(0).uniform(-1, 1, (T, 2))
    # drive joint1 into +3 rad, hold it there, then swing it into -3 rad (limit engaged twice)
    a = np.zeros((T, 2))
    a[:, 0] = 0.2
    a[:, 1] = np.where(np.arange(T) < 25, 1.0, -1.0)
    return a


def _gym_episode(kind: str, seed: int) -> dict[str, np.ndarray]:
    """Gymnasium's episode: the MuJoCo state before each step, obs and reward after it."""
    env = gym.make("Reacher-v5").unwrapped
    obs0, _ = env.reset(seed=seed)
    actions = _actions(kind)
    rec = {k: [] for k in ("qpos", "qvel", "warm", "tip", "obs", "reward", "qpos_next", "tip_fresh")}
    for a in actions:
        d = env.data
        rec["qpos"].append(d.qpos.copy())
        rec["qvel"].append(d.qvel.copy())
        rec["warm"].append(d.qacc_warmstart.copy())
        rec["tip"].append((env.get_body_com("fingertip") - env.get_body_com("target"))[:2].copy())
        obs, reward, terminated, truncated, _ = env.step(a)
        assert not terminated and not truncated
        rec["obs"].append(obs)
        rec["reward"].append(reward)
        rec["qpos_next"].append(env.data.qpos.copy())
        fresh = mujoco.MjData(env.model)  # kinematics at the final qpos, for the lag check
        fresh.qpos[:] = env.data.qpos
        mujoco.mj_kinematics(env.model, fresh)
        rec["tip_fresh"].append((fresh.body("fingertip").xpos - fresh.body("target").xpos)[:2])
    out = {k: np.asarray(v) for k, v in rec.items()}
    out["obs0"], out["actions"] = obs0, actions
    # a step engages the limit if joint1 is within 0.05 rad of it (or beyond) at either end
    q1 = np.abs(np.stack([out["qpos"][:, 1], out["qpos_next"][:, 1]]))
    out["limit"] = (q1 > LIMIT - 0.05).any(axis=0)
    return out


@pytest.fixture(scope="module")
def env() -> Reacher:
    return Reacher()


@pytest.fixture(scope="module", params=["dense", "sparse"])
def physics(request, env) -> Reacher:
    """The env with each of MJX's mass-matrix layouts: both must be Gymnasium's physics."""
    return env if request.param == "dense" else Reacher(jacobian=request.param)


@pytest.fixture(scope="module")
def step_fn(physics):
    return jax.jit(lambda s, a: physics.step(s, a, physics.default_params()))


@pytest.fixture(scope="module")
def from_ref(physics):
    return jax.jit(physics.state_from_qpos_qvel)


@pytest.fixture(scope="module", params=["random", "limit"])
def episode(request):
    return request.param, _gym_episode(request.param, seed=3)


def _close(x, ref, atol, rtol):
    """``|x - ref| <= atol (1 + scale) + rtol |ref|``, scale = max |ref| of each column.

    The atol term scales with the column's magnitude: a float32 rounding of a velocity that swings
    through +-40 rad/s stays of order eps * 40 when the velocity itself is near 0.
    """
    ref = np.asarray(ref, np.float64)
    err = np.abs(np.asarray(x, np.float64) - ref)
    scale = np.abs(ref).max(axis=0) if ref.ndim > 1 else np.abs(ref).max()
    return err <= atol * (1 + scale) + rtol * np.abs(ref), err


# ----------------------------------------------------------------------------- the model file
def test_model_file_has_gymnasium_physics():
    import os

    ref = mujoco.MjModel.from_xml_path(
        os.path.join(os.path.dirname(gym.__file__), "envs", "mujoco", "assets", "reacher.xml")
    )
    ours = mujoco.MjModel.from_xml_path(XML_PATH)
    fields = (
        "body_mass body_inertia body_pos body_ipos body_quat jnt_type jnt_range jnt_limited jnt_axis"
        " qpos0 dof_armature dof_damping jnt_stiffness actuator_gear actuator_ctrlrange actuator_ctrllimited"
    )
    for field in fields.split():
        np.testing.assert_array_equal(getattr(ours, field), getattr(ref, field), err_msg=field)
    assert ours.opt.integrator == ref.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert ours.opt.timestep == ref.opt.timestep == 0.01
    assert not np.any(ours.geom_contype) and not np.any(ours.geom_conaffinity)
    # identical C MuJoCo trajectories, joint1 limit engaged
    d_ours, d_ref = mujoco.MjData(ours), mujoco.MjData(ref)
    for a in np.concatenate([_actions("random"), _actions("limit")]):
        d_ours.ctrl[:] = d_ref.ctrl[:] = a
        mujoco.mj_step(ours, d_ours, nstep=2)
        mujoco.mj_step(ref, d_ref, nstep=2)
    np.testing.assert_array_equal(d_ours.qpos, d_ref.qpos)
    np.testing.assert_array_equal(d_ours.qvel, d_ref.qvel)


# ----------------------------------------------------------------------------- equivalence
def test_reset_observation_matches_gymnasium(from_ref, env, episode):
    _, ref = episode
    state = from_ref(ref["qpos"][0], ref["qvel"][0])
    ok, err = _close(env.observation(state), ref["obs0"], 1e-6, 1e-5)
    assert ok.all(), err.max()


def test_step_matches_gymnasium_from_reference_state(step_fn, from_ref, episode):
    kind, ref = episode
    obs, rew = [], []
    for t in range(T):
        state = from_ref(ref["qpos"][t], ref["qvel"][t], ref["warm"][t], t)
        out = step_fn(state, jnp.asarray(ref["actions"][t], jnp.float32))
        obs.append(np.asarray(out.obs))
        rew.append(float(out.reward))
        assert not out.terminated and bool(out.truncated) == (t == T - 1)
    obs, rew = np.asarray(obs), np.asarray(rew)
    assert kind == "random" or ref["limit"].sum() >= 10  # the limit episode sits in the limit
    ok, err = _close(obs, ref["obs"], 1e-6, 1e-5)
    assert ok.all(), (err.max(axis=0), np.argwhere(~ok))
    ok, err = _close(rew, ref["reward"], 1e-6, 1e-5)
    assert ok.all(), err.max()
    # Gymnasium's fingertip lags the final qpos (RK4 stage-4 kinematics, issue 1690); so does ours
    lag = np.abs(ref["obs"][:, 8:] - ref["tip_fresh"]).max(axis=1)
    ours = np.abs(obs[:, 8:] - ref["obs"][:, 8:]).max()
    print(f"\n{kind}: {ref['limit'].sum()} steps at the limit; fingertip lag median {np.median(lag):.1e} m, ")
    print(f"max {lag.max():.1e} m; MJX vs Gymnasium fingertip {ours:.1e} m")
    assert 1e-7 < lag.max() < 1e-2 and ours < lag.max() / 100


def test_episode_matches_gymnasium_free_running(step_fn, from_ref, episode):
    kind, ref = episode
    state = from_ref(ref["qpos"][0], ref["qvel"][0])
    obs, rew = [], []
    for t in range(T):
        out = step_fn(state, jnp.asarray(ref["actions"][t], jnp.float32))
        state = out.state
        obs.append(np.asarray(out.obs))
        rew.append(float(out.reward))
    obs, rew = np.asarray(obs), np.asarray(rew)
    ok, err = _close(obs, ref["obs"], 1e-5, 1e-5)
    assert ok.all(), err.max(axis=0)
    ok, err = _close(rew, ref["reward"], 1e-5, 1e-5)
    assert ok.all(), err.max()


# ----------------------------------------------------------------------------- reset distribution
def test_reset_distribution_moments(env):
    n = 4096
    keys = jax.random.split(jax.random.key(0), n)
    states, obs = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, env.default_params())
    qpos, qvel = np.asarray(states.qpos, np.float64), np.asarray(states.qvel, np.float64)

    def check_uniform(x, half_width):  # mean and variance of U(-h, h), 5 standard errors
        var = half_width**2 / 3
        assert np.all(np.abs(x) <= half_width)
        assert np.all(np.abs(x.mean(0)) < 5 * np.sqrt(var / n))
        sd_var = np.sqrt((half_width**4 / 5 - var**2) / n)
        assert np.all(np.abs(x.var(0) - var) < 5 * sd_var)

    check_uniform(qpos[:, :2], 0.1)
    check_uniform(qvel[:, :2], 0.005)
    np.testing.assert_array_equal(qvel[:, 2:], 0.0)
    goal = qpos[:, 2:]
    r = np.linalg.norm(goal, axis=1)
    assert r.max() < 0.2
    # uniform on the disk of radius 0.2: (r / 0.2)^2 ~ U(0, 1); E r = 2/15; Var goal_x = 0.01
    u = np.sort((r / 0.2) ** 2)
    ks = np.max(np.abs(u - np.arange(1, n + 1) / n))
    assert ks < 1.95 / np.sqrt(n)  # Kolmogorov-Smirnov at the 0.1% level
    assert abs(r.mean() - 2 / 15) < 5 * np.sqrt((0.02 - (2 / 15) ** 2) / n)
    assert np.all(np.abs(goal.mean(0)) < 5 * np.sqrt(0.01 / n))
    angle = np.arctan2(goal[:, 1], goal[:, 0])
    assert abs(np.cos(angle).mean()) < 5 / np.sqrt(2 * n) and abs(np.sin(angle).mean()) < 5 / np.sqrt(2 * n)
    np.testing.assert_allclose(obs[:, 4:6], goal, atol=0)
    assert np.all(np.isfinite(np.asarray(obs)))


# ----------------------------------------------------------------------------- contract
def test_contract_jit_vmap_two_seeds(env):
    params = env.default_params()
    reset = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, None)))
    states, obs = reset(jax.random.split(jax.random.key(1), 2), params)
    assert obs.shape == (2, env.obs_dim) and obs.dtype == jnp.float32
    keys = jax.random.split(jax.random.key(2), 3)
    for k in keys:
        action = jax.random.uniform(k, (2, env.action_dim), minval=-1, maxval=1)
        out = step(states, action, params)
        for x in (out.obs, out.reward, *jax.tree.leaves(out.state)):
            assert np.all(np.isfinite(np.asarray(x)))
        assert out.reward.shape == out.terminated.shape == out.truncated.shape == (2,)
        assert not out.terminated.any() and not out.truncated.any()
        # the planner's reward on the transition is the env's
        np.testing.assert_allclose(jax.vmap(env.reward)(states, action, out.state), out.reward, rtol=1e-6)
        states = out.state
    np.testing.assert_array_equal(states.t, [3, 3])
    last = step(states._replace(t=jnp.full(2, T - 1, jnp.int32)), jnp.zeros((2, 2)), params)
    assert last.truncated.all() and not last.terminated.any()


# ----------------------------------------------------------------------------- mass-matrix layout
def _primitives(env: Reacher, name: str) -> int:
    """How many ``name`` equations the jaxpr of one MJX forward pass holds (sub-jaxprs included)."""
    data = env._data0
    jaxpr = jax.make_jaxpr(lambda d: mjx.forward(env.model, d))(data)

    def subs(params):
        for v in params.values():
            for x in v if isinstance(v, (tuple, list)) else (v,):
                if isinstance(x, jax.extend.core.ClosedJaxpr):
                    yield x.jaxpr
                elif isinstance(x, jax.extend.core.Jaxpr):
                    yield x

    def count(j):
        return sum((eqn.primitive.name == name) + sum(map(count, subs(eqn.params))) for eqn in j.eqns)

    return count(jaxpr.jaxpr)


def test_sparse_layout_factors_the_mass_matrix_without_cholesky(env):
    # a forward pass factors the mass matrix (by Cholesky in the dense layout, by MuJoCo's LDL in the
    # sparse one) and the constraint solver's Newton step factors its Hessian by Cholesky in both
    dense_n, sparse_n = _primitives(env, "cholesky"), _primitives(Reacher(jacobian="sparse"), "cholesky")
    assert 0 < sparse_n < dense_n, (sparse_n, dense_n)
    with pytest.raises(ValueError, match="jacobian must be one of"):
        Reacher(jacobian="auto")
