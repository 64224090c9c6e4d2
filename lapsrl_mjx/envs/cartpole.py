"""Cartpole with a continuous action, Gymnasium ``CartPole-v1`` physics, in JAX.

The paper's Cartpole is Gymnasium's ``CartPoleEnv.step`` (``"euler"`` integrator: the position moves with
the *old* velocity) with the discrete push of +-10 N replaced by a continuous ``a`` in ``[-1, 1]``, force
``10 * a``.

============  ====================  ===========================================
index         observation           termination
============  ====================  ===========================================
0             cart position x       ``|x| > 2.4``
1             cart velocity x_dot
2             pole angle theta      ``|theta| > 12 deg`` (``12 * 2 * pi / 360``)
3             pole ang. vel.
============  ====================  ===========================================

========  ======================  ===============================================
action    range                   meaning
========  ======================  ===============================================
``[1]``   ``[-1, 1]`` (clipped)   force on the cart ``force_mag * a`` newtons
========  ======================  ===============================================

Reward 1 for every step, the terminating one included; ``Step.truncated`` only where the time limit
(``max_steps``, 200 in the paper) is hit without termination. No auto-reset: a terminated state steps on
(callers keep an "alive" mask). Derived constants (total mass) are computed in ``dynamics``, never stored.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from lapsrl_mjx.envs.base import Step


class CartpoleParams(NamedTuple):
    """Physical constants (traced, vmappable). Defaults are Gymnasium's."""

    gravity: float | jax.Array = 9.8
    masscart: float | jax.Array = 1.0
    masspole: float | jax.Array = 0.1
    length: float | jax.Array = 0.5  # half the pole's length
    force_mag: float | jax.Array = 10.0
    tau: float | jax.Array = 0.02
    theta_threshold: float | jax.Array = 12 * 2 * math.pi / 360
    x_threshold: float | jax.Array = 2.4
    reset_bound: float | jax.Array = 0.05


class CartpoleState(NamedTuple):
    vector: jax.Array  # [4] = (x, x_dot, theta, theta_dot)
    t: jax.Array  # int32, steps taken in this episode


def dynamics(state_vector: jax.Array, action: jax.Array, params: CartpoleParams) -> jax.Array:
    """One Euler step of Gymnasium's cart-pole equations: ``[4]``, ``action`` ``[1]`` or scalar (clipped to
    ``[-1, 1]``, force ``force_mag * a``) -> the next ``[4]``."""
    x, x_dot, theta, theta_dot = state_vector[0], state_vector[1], state_vector[2], state_vector[3]
    a = jnp.clip(jnp.reshape(action, ()), -1.0, 1.0)
    force = params.force_mag * a
    total_mass = params.masspole + params.masscart
    polemass_length = params.masspole * params.length
    costheta = jnp.cos(theta)
    sintheta = jnp.sin(theta)
    temp = (force + polemass_length * theta_dot**2 * sintheta) / total_mass
    thetaacc = (params.gravity * sintheta - costheta * temp) / (
        params.length * (4.0 / 3.0 - params.masspole * costheta**2 / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    return jnp.stack(
        [
            x + params.tau * x_dot,
            x_dot + params.tau * xacc,
            theta + params.tau * theta_dot,
            theta_dot + params.tau * thetaacc,
        ]
    )


def is_terminal(state_vector: jax.Array, params: CartpoleParams) -> jax.Array:
    """Bool scalar: the cart left ``[-x_threshold, x_threshold]`` or the pole fell past the angle."""
    return (jnp.abs(state_vector[0]) > params.x_threshold) | (
        jnp.abs(state_vector[2]) > params.theta_threshold
    )


@dataclasses.dataclass(frozen=True)
class Cartpole:
    """Continuous-action Cartpole (stateless; static settings only; ``max_steps`` the time limit)."""

    max_steps: int = 200
    obs_dim: int = 4
    action_dim: int = 1

    def default_params(self) -> CartpoleParams:
        return CartpoleParams()

    def reset(self, key: jax.Array, params: CartpoleParams) -> tuple[CartpoleState, jax.Array]:
        """Uniform state in ``[-reset_bound, reset_bound]^4``, ``t = 0``."""
        vector = jax.random.uniform(key, (4,), minval=-params.reset_bound, maxval=params.reset_bound)
        return CartpoleState(vector=vector, t=jnp.zeros((), jnp.int32)), vector

    def step(self, state: CartpoleState, action: jax.Array, params: CartpoleParams) -> Step:
        """Advance one step; reward 1, termination and truncation kept apart."""
        vector = dynamics(state.vector, action, params)
        t = state.t + 1
        terminated = is_terminal(vector, params)
        truncated = (t >= self.max_steps) & ~terminated
        return Step(
            state=CartpoleState(vector=vector, t=t),
            obs=vector,
            reward=jnp.ones((), vector.dtype),
            terminated=terminated,
            truncated=truncated,
        )
