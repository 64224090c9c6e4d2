"""Gymnasium's Reacher-v5 simulated with MuJoCo MJX (paper section "Continuous MDPs").

A two-link planar arm (``assets/reacher.xml``: RK4, timestep 0.01 s, two physics steps per
action so ``dt = 0.02`` s) moves its fingertip to a target. Physics, observation, reward, reset
distribution and episode length are those of ``gymnasium.make("Reacher-v5")``; the equivalence is
tested step by step in ``tests/test_reacher_env.py``.

Observation, shape ``[10]`` (the order of Gymnasium's ``_get_obs``):

    | idx | quantity                                   | unit  |
    | --- | ------------------------------------------ | ----- |
    | 0   | cos(joint0)                                | -     |
    | 1   | cos(joint1)                                | -     |
    | 2   | sin(joint0)                                | -     |
    | 3   | sin(joint1)                                | -     |
    | 4   | target x (qpos of slide ``target_x``)      | m     |
    | 5   | target y (qpos of slide ``target_y``)      | m     |
    | 6   | angular velocity of joint0                 | rad/s |
    | 7   | angular velocity of joint1                 | rad/s |
    | 8   | fingertip x - target x (body positions)    | m     |
    | 9   | fingertip y - target y (body positions)    | m     |

Action, shape ``[2]``, in ``[-1, 1]``: the controls of the motors on joint0 and joint1 (gear 200).
MuJoCo clamps the control to the range; the reward's control cost uses the action as given, as
Gymnasium does.

Reward after the physics step: ``-w_dist * ||fingertip - target|| - w_ctrl * sum(action**2)`` with
``w_dist = w_ctrl = 1`` (Gymnasium's code defaults). Never terminates; truncated after
``params.max_steps = 50`` steps.

Body positions after a step (Gymnasium issue 1690): Gymnasium reads ``data.xpos`` straight after
``mj_step`` without recomputing kinematics; with RK4 they belong to the fourth RK stage of the last
substep (``qpos_start + h * k3_qvel``), not to the final ``qpos``. This env keeps the ``xpos`` that
``mjx.step`` leaves (the same stage structure), so observation entries 8-9 and the distance reward use
these lagged positions, exactly as Gymnasium's. At reset the positions are consistent (Gymnasium's
``mj_forward`` in ``set_state``; here ``mjx.kinematics``).

Solver: the joint1 limit is the model's only active constraint (the target slides are limited at
+-0.27 as in Gymnasium, but the goal stays inside radius 0.2 and never moves). Defaults:
``opt.iterations = 1``, ``opt.ls_iterations = 1`` and the solver warm start disabled, so each solve
starts from the unconstrained acceleration; with one active constraint a single Newton step from
there reaches the converged solution (tests/test_reacher_env.py; docs/experiments.md).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import jax
import jax.numpy as jnp

from lapsrl_mjx.envs import _quiet_mjx  # noqa: F401  (first: mujoco.mjx without its Warp probe's output)

# isort: split
import mujoco
from mujoco import mjx

from lapsrl_mjx.envs.base import Step

XML_PATH = os.path.join(os.path.dirname(__file__), "assets", "reacher.xml")

FRAME_SKIP = 2
GOAL_RADIUS = 0.2
QPOS_NOISE = 0.1
QVEL_NOISE = 0.005


class ReacherParams(NamedTuple):
    """Traced settings of Reacher-v5 (vmappable).

    Attributes:
        reward_dist_weight: weight of the fingertip-target distance in the reward.
        reward_control_weight: weight of ``sum(action**2)`` in the reward.
        max_steps: episode length; ``Step.truncated`` is true once this many steps were taken.
    """

    reward_dist_weight: jax.Array | float = 1.0
    reward_control_weight: jax.Array | float = 1.0
    max_steps: jax.Array | int = 50


class ReacherState(NamedTuple):
    """The whole simulator state of one Reacher env (all that ``mjx.step`` reads, plus the clock).

    Attributes:
        qpos: ``[4]`` joint0, joint1 (rad), target_x, target_y (m).
        qvel: ``[4]`` joint velocities (the target's are 0).
        qacc_warmstart: ``[4]`` MuJoCo's solver warm start, carried as C MuJoCo carries it.
        tip_minus_target: ``[2]`` fingertip minus target (x, y) from the body positions that the
            last physics step left (see the module docstring on the lag).
        t: int32 scalar, env steps taken in this episode.
    """

    qpos: jax.Array
    qvel: jax.Array
    qacc_warmstart: jax.Array
    tip_minus_target: jax.Array
    t: jax.Array


class Reacher:
    """MJX Reacher-v5: a stateless env; the MJX model is compiled once here.

    Args:
        solver_iterations: ``opt.iterations`` of the constraint solver (Gymnasium: 100).
        ls_iterations: ``opt.ls_iterations`` of its line search (Gymnasium: 50).
        warmstart: start the solver from the previous step's acceleration (MuJoCo's default)
            instead of the unconstrained one.
        jacobian: ``"dense"`` or ``"sparse"``, MJX's layout of the mass matrix (``opt.jacobian``;
            MuJoCo's AUTO is dense at this size). Dense factors and solves it with the
            batched Cholesky and triangular-solve library calls, sparse with MuJoCo's tree-based
            LDL in fused element-wise code; the physics is the same to float32 rounding (tested).
        xml_path: the MJCF file.
    """

    obs_dim = 10
    action_dim = 2
    frame_skip = FRAME_SKIP

    def __init__(
        self,
        solver_iterations: int = 1,
        ls_iterations: int = 1,
        warmstart: bool = False,
        jacobian: str = "dense",
        xml_path: str = XML_PATH,
    ):
        layouts = {"dense": mujoco.mjtJacobian.mjJAC_DENSE, "sparse": mujoco.mjtJacobian.mjJAC_SPARSE}
        if jacobian not in layouts:
            raise ValueError(f"jacobian must be one of {sorted(layouts)}, got {jacobian!r}")
        mj_model = mujoco.MjModel.from_xml_path(xml_path)
        mj_model.opt.jacobian = layouts[jacobian]
        mj_model.opt.iterations = solver_iterations
        mj_model.opt.ls_iterations = ls_iterations
        if not warmstart:
            mj_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART
        self.mj_model = mj_model
        self.model = mjx.put_model(mj_model, impl="jax")
        self._data0 = mjx.make_data(self.model, impl="jax")
        self._tip_id = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "fingertip")
        self._target_id = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "target")
        self.init_qpos = jnp.asarray(mj_model.qpos0, jnp.float32)  # [0, 0, 0.1, -0.1] (slide refs)
        self.dt = FRAME_SKIP * mj_model.opt.timestep
        # the action box: the motors' control range (MuJoCo clamps to it; Gymnasium's action space)
        self.action_low = tuple(float(x) for x in mj_model.actuator_ctrlrange[:, 0])
        self.action_high = tuple(float(x) for x in mj_model.actuator_ctrlrange[:, 1])

    @staticmethod
    def default_params() -> ReacherParams:
        return ReacherParams()

    # ------------------------------------------------------------------ state <-> MJX data
    def _tip_minus_target(self, d: mjx.Data) -> jax.Array:
        return (d.xpos[self._tip_id] - d.xpos[self._target_id])[:2]

    def state_from_qpos_qvel(
        self,
        qpos: jax.Array,
        qvel: jax.Array,
        qacc_warmstart: jax.Array | None = None,
        t: jax.Array | int = 0,
    ) -> ReacherState:
        """State with the given joints (like Gymnasium's ``set_state``: kinematics recomputed).

        Args:
            qpos: ``[4]``; qvel: ``[4]``; qacc_warmstart: ``[4]`` or None for zeros (MuJoCo's
                value after ``mj_resetData``); t: steps already taken.
        """
        qpos = jnp.asarray(qpos, jnp.float32)
        qvel = jnp.asarray(qvel, jnp.float32)
        warm = jnp.zeros_like(qvel) if qacc_warmstart is None else jnp.asarray(qacc_warmstart, jnp.float32)
        d = mjx.kinematics(self.model, self._data0.replace(qpos=qpos))
        return ReacherState(qpos, qvel, warm, self._tip_minus_target(d), jnp.asarray(t, jnp.int32))

    # ------------------------------------------------------------------ interface
    def reset(self, key: jax.Array, params: ReacherParams) -> tuple[ReacherState, jax.Array]:
        """Draws the initial state of Gymnasium's ``reset_model``.

        qpos of the arm ~ U(-0.1, 0.1) (``init_qpos`` is 0 there); goal ~ U([-0.2, 0.2]^2)
        rejected until its norm is below 0.2 (an exact ``lax.while_loop``, acceptance pi/4);
        qvel of the arm ~ U(-0.005, 0.005), of the target 0.

        Returns:
            ``(state, obs)`` with ``obs`` of shape ``[10]``.
        """
        del params
        k_qpos, k_qvel, k_goal = jax.random.split(key, 3)
        arm_qpos = self.init_qpos[:2] + jax.random.uniform(
            k_qpos, (2,), minval=-QPOS_NOISE, maxval=QPOS_NOISE
        )
        arm_qvel = jax.random.uniform(k_qvel, (2,), minval=-QVEL_NOISE, maxval=QVEL_NOISE)

        def draw(k):
            return jax.random.uniform(k, (2,), minval=-GOAL_RADIUS, maxval=GOAL_RADIUS)

        def rejected(carry):
            return jnp.linalg.norm(carry[1]) >= GOAL_RADIUS

        def redraw(carry):
            k, _ = carry
            k, k_draw = jax.random.split(k)
            return k, draw(k_draw)

        k_goal, k_first = jax.random.split(k_goal)
        _, goal = jax.lax.while_loop(rejected, redraw, (k_goal, draw(k_first)))

        qpos = jnp.concatenate([arm_qpos, goal])
        qvel = jnp.concatenate([arm_qvel, jnp.zeros(2)])
        state = self.state_from_qpos_qvel(qpos, qvel)
        return state, self.observation(state)

    def step(self, state: ReacherState, action: jax.Array, params: ReacherParams) -> Step:
        """One env step (two physics steps) of Gymnasium's ``ReacherEnv.step``."""
        next_state = self.dynamics(state, action)
        return Step(
            state=next_state,
            obs=self.observation(next_state),
            reward=self.reward(state, action, next_state, params),
            terminated=jnp.zeros((), bool),
            truncated=next_state.t >= params.max_steps,
        )

    # ------------------------------------------------------------------ planner pieces
    def dynamics(self, state: ReacherState, action: jax.Array) -> ReacherState:
        """The true MJX dynamics: ``FRAME_SKIP`` calls of ``mjx.step`` with ``ctrl = action``.

        Pure and jittable; what a planner rolls out. Args: state, action ``[2]``.
        """
        d = self._data0.replace(
            qpos=state.qpos,
            qvel=state.qvel,
            qacc_warmstart=state.qacc_warmstart,
            ctrl=jnp.asarray(action, jnp.float32),
        )
        d, _ = jax.lax.scan(lambda d, _: (mjx.step(self.model, d), None), d, None, length=FRAME_SKIP)
        return ReacherState(d.qpos, d.qvel, d.qacc_warmstart, self._tip_minus_target(d), state.t + 1)

    def reward(
        self,
        state: ReacherState,
        action: jax.Array,
        next_state: ReacherState,
        params: ReacherParams | None = None,
    ) -> jax.Array:
        """Gymnasium's ``_get_rew`` on the state after the step (``state`` is unused)."""
        del state
        params = ReacherParams() if params is None else params
        dist = jnp.linalg.norm(next_state.tip_minus_target)
        ctrl = jnp.sum(jnp.square(action))
        return -params.reward_dist_weight * dist - params.reward_control_weight * ctrl

    @staticmethod
    def observation(state: ReacherState) -> jax.Array:
        """The ``[10]`` observation of the table in the module docstring."""
        theta = state.qpos[:2]
        return jnp.concatenate(
            [jnp.cos(theta), jnp.sin(theta), state.qpos[2:], state.qvel[:2], state.tip_minus_target]
        )
