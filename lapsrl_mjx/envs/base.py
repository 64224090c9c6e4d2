"""The project's environment interface (gymnax-style: stateless env objects, explicit state).

An environment is an object whose constructor takes only static settings (it may compile a model
once); everything that changes lives in an explicit ``State`` pytree and everything physical that
one may vmap over lives in a ``Params`` pytree. Both methods are pure and jittable:

    state, obs = env.reset(key, params)
    step = env.step(state, action, params)        # -> Step

Termination and time-limit truncation are kept apart (``Step.terminated`` / ``Step.truncated``).
Library code is written for one environment; ``jax.vmap`` adds seeds.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax


class Step(NamedTuple):
    """Result of one environment step."""

    state: Any  # the next environment state (a pytree)
    obs: jax.Array  # [obs_dim], after the step
    reward: jax.Array  # scalar
    terminated: jax.Array  # scalar bool, the MDP reached a terminal state
    truncated: jax.Array  # scalar bool, the time limit was hit (and not terminated)
