"""The MJX Reacher behind Brax's ``Env`` interface, for Brax's training code (PPO baseline).

``BraxReacher`` is a ``brax.envs.base.Env`` over ``lapsrl_mjx.envs.reacher.Reacher``: the same
physics, observation and reward; ``State.pipeline_state`` is the ``ReacherState`` pytree.

Brax conventions kept: ``reset(rng)`` takes a raw ``uint32[2]`` key (``jax.random.PRNGKey``) or a
typed key; ``done`` is always 0 because Reacher never terminates, and the 50-step time limit is
left to Brax's ``EpisodeWrapper`` (``envs.training.wrap(env, episode_length=50)`` or
``wrap_for_brax_training``), which records it in ``info["truncation"]``. ``metrics`` carries
``reward_dist`` and ``reward_ctrl`` as Gymnasium's ``info`` does.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from lapsrl_mjx.envs import _quiet_mjx  # noqa: F401  (before brax, which imports mujoco.mjx)

# isort: split
from brax.envs.base import Env, State

from lapsrl_mjx.envs.reacher import Reacher, ReacherParams


def _typed_key(rng: jax.Array) -> jax.Array:
    if jax.dtypes.issubdtype(rng.dtype, jax.dtypes.prng_key):
        return rng
    return jax.random.wrap_key_data(rng)


class BraxReacher(Env):
    """Reacher-v5 on MJX as a Brax environment.

    Args:
        env: the project env to wrap (a fresh ``Reacher()`` if None).
        params: its traced settings (defaults if None); ``max_steps`` is not used here.
    """

    def __init__(self, env: Reacher | None = None, params: ReacherParams | None = None):
        self.env = Reacher() if env is None else env
        self.params = self.env.default_params() if params is None else params

    def reset(self, rng: jax.Array) -> State:
        state, obs = self.env.reset(_typed_key(rng), self.params)
        zero = jnp.zeros(())
        return State(
            pipeline_state=state,
            obs=obs,
            reward=zero,
            done=zero,
            metrics={"reward_dist": zero, "reward_ctrl": zero},
        )

    def step(self, state: State, action: jax.Array) -> State:
        prev = state.pipeline_state
        nxt = self.env.dynamics(prev, action)
        reward_dist = -self.params.reward_dist_weight * jnp.linalg.norm(nxt.tip_minus_target)
        reward_ctrl = -self.params.reward_control_weight * jnp.sum(jnp.square(action))
        metrics = dict(state.metrics, reward_dist=reward_dist, reward_ctrl=reward_ctrl)
        return state.replace(
            pipeline_state=nxt,
            obs=self.env.observation(nxt),
            reward=reward_dist + reward_ctrl,
            done=jnp.zeros_like(state.done),
            metrics=metrics,
        )

    @property
    def observation_size(self) -> int:
        return Reacher.obs_dim

    @property
    def action_size(self) -> int:
        return Reacher.action_dim

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        return self.env.dt
