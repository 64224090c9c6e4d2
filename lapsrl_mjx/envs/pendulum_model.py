"""What the Pendulum gives model-based LaPSRL (``models/dynamics.ModelSpec``).

The modelled state is the environment's own ``[theta, theta_dot]``. The network maps the features

    x = [cos theta, sin theta, theta_dot / 8, u / 2]                                   shape [4]

to the normalised change of the state

    y = [(theta' - theta) / 0.4, (theta_dot' - theta_dot) / 1.0]                       shape [2]

The scales
are the largest changes one step can make (``|theta' - theta| <= max_speed * dt = 0.4``; the angular
acceleration is at most ``15 + 3 * 2 = 21`` rad/s^2, 1.05 rad/s in ``dt = 0.05``), so the targets lie in
``[-1.05, 1.05]``. The reward is Pendulum-v1's (known to the agent, as in the paper); the model's error is the
one-step angle error (rad, wrapped).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from lapsrl_mjx.envs import pendulum
from lapsrl_mjx.models.dynamics import ModelSpec

IN_DIM, OUT_DIM = 4, 2
MAX_SPEED, MAX_TORQUE = 8.0, 2.0
DQ, DV = 0.4, 1.0  # the delta targets' scales (rad, rad/s)
PARAMS = pendulum.PendulumParams()


def observe(state: pendulum.PendulumState) -> jax.Array:
    return state.vector


def features(s: jax.Array, a: jax.Array) -> jax.Array:
    return jnp.concatenate([jnp.cos(s[:1]), jnp.sin(s[:1]), s[1:] / MAX_SPEED, a / MAX_TORQUE])


def targets(s: jax.Array, a: jax.Array, s_next: jax.Array) -> jax.Array:
    return jnp.stack([(s_next[0] - s[0]) / DQ, (s_next[1] - s[1]) / DV])


def next_state(s: jax.Array, a: jax.Array, y: jax.Array) -> jax.Array:
    return s + jnp.stack([DQ * y[0], DV * y[1]])


def reward(s: jax.Array, a: jax.Array, s_next: jax.Array) -> jax.Array:
    del s_next
    return pendulum.reward(s, a, PARAMS)


def angle_error(predicted: jax.Array, true: jax.Array) -> jax.Array:
    return jnp.abs(pendulum.angle_normalize(predicted[0] - true[0]))


def spec(env: pendulum.Pendulum) -> ModelSpec:
    """The Pendulum's :class:`~lapsrl_mjx.models.dynamics.ModelSpec`, within ``env``'s action box."""
    return ModelSpec(
        IN_DIM,
        OUT_DIM,
        observe,
        features,
        targets,
        next_state,
        reward,
        angle_error,
        env.action_low,
        env.action_high,
    )
