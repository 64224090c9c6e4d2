"""A one-dimensional point mass with a quadratic cost: a task small enough to train TD3 and PPO in tests.

The mass sits at ``x`` and the action sets its velocity: ``x' = x + dt clip(a, -1, 1)`` (``dt = 0.1``).
Reward ``-(x'^2 + 0.1 a^2)``; the start ``x ~ U(-1, 1)``; never terminates, truncated after
``params.max_steps = 50`` steps (Reacher's episode structure). Observation ``[x]``, action ``[1]``
in ``[-1, 1]``. Moving to 0 and staying there is optimal (a return near ``-1.7`` from ``|x| = 1``,
``-0.6`` on average); uniformly random actions score about ``-17`` on average.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from lapsrl_mjx.envs.base import Step

DT = 0.1
CONTROL_COST = 0.1


class PointMassParams(NamedTuple):
    max_steps: jax.Array | int = 50


class PointMassState(NamedTuple):
    x: jax.Array  # [] position
    t: jax.Array  # int32 steps taken


class PointMass:
    """Stateless env with the interface of ``envs/base.py`` (the same methods Reacher has)."""

    obs_dim = 1
    action_dim = 1

    @staticmethod
    def default_params() -> PointMassParams:
        return PointMassParams()

    def reset(self, key: jax.Array, params: PointMassParams) -> tuple[PointMassState, jax.Array]:
        del params
        state = PointMassState(jax.random.uniform(key, (), minval=-1.0, maxval=1.0), jnp.zeros((), jnp.int32))
        return state, state.x[None]

    def step(self, state: PointMassState, action: jax.Array, params: PointMassParams) -> Step:
        a = jnp.clip(action[0], -1.0, 1.0)
        x = state.x + DT * a
        nxt = PointMassState(x, state.t + 1)
        return Step(
            state=nxt,
            obs=x[None],
            reward=-(x**2) - CONTROL_COST * action[0] ** 2,
            terminated=jnp.zeros((), bool),
            truncated=nxt.t >= params.max_steps,
        )
