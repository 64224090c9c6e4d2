"""Gymnasium's ``Pendulum-v1`` swing-up in JAX.

The equations, constants, reward, observation and time limit are those of
``gymnasium.envs.classic_control.PendulumEnv`` (with the ``TimeLimit`` of 200 steps that
``gymnasium.make`` adds). The state is the angle ``theta`` (0 = upright) and the angular velocity:

    u        = clip(a, -max_torque, max_torque)
    reward   = -(normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2)          (of the state before the step)
    theta_dot' = clip(theta_dot + (3 g / (2 l) sin(theta) + 3 / (m l^2) u) dt, -max_speed, max_speed)
    theta'     = theta + theta_dot' dt                                      (semi-implicit Euler)

============  ======================  =====================================
index         observation             range
============  ======================  =====================================
0             ``cos(theta)``          ``[-1, 1]``
1             ``sin(theta)``          ``[-1, 1]``
2             ``theta_dot``           ``[-8, 8]``
============  ======================  =====================================

========  ======================  ===============================================
action    range                   meaning
========  ======================  ===============================================
``[1]``   ``[-2, 2]`` (clipped)   torque on the joint, newton metres
========  ======================  ===============================================

The episode never terminates; ``Step.truncated`` is set on the step that reaches ``params.max_steps``.
Resets draw ``theta`` uniformly in ``[-pi, pi]`` and ``theta_dot`` in ``[-1, 1]``, as Gymnasium does.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from lapsrl_mjx.envs.base import Step


class PendulumParams(NamedTuple):
    """Physical constants (traced, vmappable). Defaults are Gymnasium's."""

    gravity: float | jax.Array = 10.0
    mass: float | jax.Array = 1.0
    length: float | jax.Array = 1.0
    dt: float | jax.Array = 0.05
    max_speed: float | jax.Array = 8.0
    max_torque: float | jax.Array = 2.0
    reset_theta: float | jax.Array = math.pi
    reset_theta_dot: float | jax.Array = 1.0
    max_steps: int | jax.Array = 200  # the TimeLimit of gymnasium.make("Pendulum-v1")


class PendulumState(NamedTuple):
    """Environment state.

    Attributes:
        vector: ``[2]`` = (theta, theta_dot); theta is not wrapped (as in Gymnasium).
        t: int32 scalar, steps taken in this episode.
    """

    vector: jax.Array
    t: jax.Array


def angle_normalize(theta: jax.Array) -> jax.Array:
    """The angle mapped into ``[-pi, pi)``."""
    return jnp.mod(theta + jnp.pi, 2 * jnp.pi) - jnp.pi


def observation(state_vector: jax.Array) -> jax.Array:
    """``[3]`` = (cos theta, sin theta, theta_dot) of a ``[2]`` state vector."""
    theta, theta_dot = state_vector[0], state_vector[1]
    return jnp.stack([jnp.cos(theta), jnp.sin(theta), theta_dot])


def reward(state_vector: jax.Array, action: jax.Array, params: PendulumParams) -> jax.Array:
    """The reward of taking ``action`` ([1] or scalar) in the state ``[2]`` (before the step)."""
    u = jnp.clip(jnp.reshape(action, ()), -params.max_torque, params.max_torque)
    theta, theta_dot = state_vector[0], state_vector[1]
    return -(angle_normalize(theta) ** 2 + 0.1 * theta_dot**2 + 0.001 * u**2)


def dynamics(state_vector: jax.Array, action: jax.Array, params: PendulumParams) -> jax.Array:
    """The next state vector ``[2]`` after one semi-implicit Euler step of length ``dt``."""
    u = jnp.clip(jnp.reshape(action, ()), -params.max_torque, params.max_torque)
    theta, theta_dot = state_vector[0], state_vector[1]
    g, m, length = params.gravity, params.mass, params.length
    acc = 3.0 * g / (2.0 * length) * jnp.sin(theta) + 3.0 / (m * length**2) * u
    new_theta_dot = jnp.clip(theta_dot + acc * params.dt, -params.max_speed, params.max_speed)
    return jnp.stack([theta + new_theta_dot * params.dt, new_theta_dot])


@dataclasses.dataclass(frozen=True)
class Pendulum:
    """Pendulum-v1 swing-up (stateless: everything that changes is in the state, constants in the params)."""

    obs_dim: int = 3
    action_dim: int = 1
    action_low: tuple[float, ...] = (-2.0,)  # Gymnasium's action space (= PendulumParams.max_torque)
    action_high: tuple[float, ...] = (2.0,)

    def default_params(self) -> PendulumParams:
        return PendulumParams()

    def reset(self, key: jax.Array, params: PendulumParams) -> tuple[PendulumState, jax.Array]:
        """``theta ~ U[-pi, pi]``, ``theta_dot ~ U[-1, 1]``, ``t = 0``."""
        high = jnp.stack([jnp.asarray(params.reset_theta), jnp.asarray(params.reset_theta_dot)])
        vector = jax.random.uniform(key, (2,), minval=-high, maxval=high)
        return PendulumState(vector=vector, t=jnp.zeros((), jnp.int32)), observation(vector)

    def step(self, state: PendulumState, action: jax.Array, params: PendulumParams) -> Step:
        """Advance one step; the reward is of the state the action was taken in."""
        vector = dynamics(state.vector, action, params)
        t = state.t + 1
        return Step(
            state=PendulumState(vector=vector, t=t),
            obs=observation(vector),
            reward=reward(state.vector, action, params),
            terminated=jnp.zeros((), bool),
            truncated=t >= params.max_steps,
        )
