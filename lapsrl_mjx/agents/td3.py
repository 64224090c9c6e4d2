"""TD3 (Fujimoto et al. 2018) with the settings of CleanRL's ``td3_continuous_action.py`` (its ``Args``
are :class:`Config`'s defaults; docs/experiments.md lists them).

Pure functions over a :class:`TD3State`, keys first; the caller owns the replay buffer (``data/buffer.py``'s
``Ring``) and the env loop. As in CleanRL, a transition's ``next_obs`` is the observation the step produced,
also at a time-limit truncation, and only ``terminated`` masks the target (a truncated step bootstraps);
the actor and the Polyak updates of all targets run on env steps that are multiples of ``policy_delay``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from lapsrl_mjx import settings
from lapsrl_mjx.models import mlp
from lapsrl_mjx.settings import NONNEG, POSITIVE, UNIT


@dataclasses.dataclass(frozen=True)
class Config:
    """CleanRL's TD3 ``Args`` (its names, but ``policy_delay`` for ``policy_frequency``); the three noise
    settings are relative to the half action range, ``buffer_size`` the replay capacity in rows."""

    hidden: int = field(default=256, metadata=POSITIVE)
    learning_rate: float = field(default=3e-4, metadata=NONNEG)
    buffer_size: int = field(default=1_000_000, metadata=POSITIVE)
    batch_size: int = field(default=256, metadata=POSITIVE)
    gamma: float = field(default=0.99, metadata=UNIT)
    tau: float = field(default=0.005, metadata=UNIT)
    exploration_noise: float = field(default=0.1, metadata=NONNEG)
    policy_noise: float = field(default=0.2, metadata=NONNEG)
    noise_clip: float = field(default=0.5, metadata=NONNEG)
    policy_delay: int = field(default=2, metadata=POSITIVE)
    learning_starts: int = field(default=25_000, metadata=NONNEG)
    action_low: float = -1.0
    action_high: float = 1.0

    def __post_init__(self):
        settings.check(self)
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size {self.batch_size} is larger than buffer_size {self.buffer_size}")
        if not self.action_low < self.action_high:
            raise ValueError(f"action_low {self.action_low} must be below action_high {self.action_high}")

    @property
    def action_scale(self) -> float:
        return (self.action_high - self.action_low) / 2.0

    @property
    def action_bias(self) -> float:
        return (self.action_high + self.action_low) / 2.0


class Transition(NamedTuple):
    """One replay row (or a batch of them, leaves with a leading batch axis)."""

    obs: jax.Array  # [obs_dim]
    action: jax.Array  # [action_dim], the action executed (after clipping)
    reward: jax.Array  # []
    next_obs: jax.Array  # [obs_dim], the observation the step produced, the final one at a truncation
    terminated: jax.Array  # [] float32, 1 for a true termination only (never for a truncation)


class TD3State(NamedTuple):
    actor: mlp.Params
    actor_target: mlp.Params
    critic: tuple[mlp.Params, mlp.Params]
    critic_target: tuple[mlp.Params, mlp.Params]
    actor_opt: Any
    critic_opt: Any


def _optimizer(cfg: Config) -> optax.GradientTransformation:
    return optax.adam(cfg.learning_rate, eps=1e-8)


def init(key: jax.Array, obs_dim: int, action_dim: int, cfg: Config) -> TD3State:
    """Fresh networks (targets are copies) and Adam states."""
    k_actor, k_q1, k_q2 = jax.random.split(key, 3)
    h = cfg.hidden
    actor = mlp.init(k_actor, (obs_dim, h, h, action_dim), "torch")
    critic = tuple(mlp.init(k, (obs_dim + action_dim, h, h, 1), "torch") for k in (k_q1, k_q2))
    opt = _optimizer(cfg)
    return TD3State(actor, actor, critic, critic, opt.init(actor), opt.init(critic))


def policy(actor: mlp.Params, obs: jax.Array, cfg: Config) -> jax.Array:
    """The deterministic policy ``tanh(net(obs)) scale + bias``: ``[..., obs_dim] -> [..., action_dim]``."""
    return mlp.apply(actor, obs, "relu", "tanh") * cfg.action_scale + cfg.action_bias


def q_value(critic: mlp.Params, obs: jax.Array, action: jax.Array) -> jax.Array:
    """One critic: ``[..., obs_dim], [..., action_dim] -> [...]``."""
    return mlp.apply(critic, jnp.concatenate([obs, action], -1), "relu")[..., 0]


def explore(key: jax.Array, state: TD3State, obs: jax.Array, cfg: Config) -> jax.Array:
    """``clip(pi(obs) + N(0, (exploration_noise scale)^2), low, high)``: ``[obs_dim] -> [action_dim]``."""
    mean = policy(state.actor, obs, cfg)
    noise = cfg.exploration_noise * cfg.action_scale * jax.random.normal(key, mean.shape)
    return jnp.clip(mean + noise, cfg.action_low, cfg.action_high)


def random_action(key: jax.Array, action_dim: int, cfg: Config) -> jax.Array:
    """A uniform action in the box (CleanRL's ``action_space.sample()`` before ``learning_starts``)."""
    return jax.random.uniform(key, (action_dim,), minval=cfg.action_low, maxval=cfg.action_high)


def target_values(key: jax.Array, state: TD3State, batch: Transition, cfg: Config) -> jax.Array:
    """The clipped double-Q target with target policy smoothing, ``[B]`` (only ``terminated`` masks)."""
    noise = jax.random.normal(key, batch.action.shape) * cfg.policy_noise
    noise = jnp.clip(noise, -cfg.noise_clip, cfg.noise_clip) * cfg.action_scale
    next_action = policy(state.actor_target, batch.next_obs, cfg) + noise
    next_action = jnp.clip(next_action, cfg.action_low, cfg.action_high)
    q_next = jnp.minimum(*(q_value(q, batch.next_obs, next_action) for q in state.critic_target))
    return batch.reward + (1.0 - batch.terminated) * cfg.gamma * q_next


def critic_update(key: jax.Array, state: TD3State, batch: Transition, cfg: Config) -> tuple[TD3State, dict]:
    """One Adam step of both critics on ``mse(Q1, y) + mse(Q2, y)``."""
    y = jax.lax.stop_gradient(target_values(key, state, batch, cfg))

    def loss(critic):
        return sum(jnp.mean((q_value(q, batch.obs, batch.action) - y) ** 2) for q in critic)

    value, grads = jax.value_and_grad(loss)(state.critic)
    updates, critic_opt = _optimizer(cfg).update(grads, state.critic_opt, state.critic)
    critic = optax.apply_updates(state.critic, updates)
    return state._replace(critic=critic, critic_opt=critic_opt), {"critic_loss": value}


def polyak(target: Any, online: Any, tau: float) -> Any:
    """``tau online + (1 - tau) target`` leaf by leaf."""
    return jax.tree.map(lambda t, p: tau * p + (1.0 - tau) * t, target, online)


def actor_update(state: TD3State, batch: Transition, cfg: Config) -> tuple[TD3State, dict]:
    """One Adam step of the actor on ``-mean Q1(s, pi(s))``, then Polyak updates of all targets."""

    def loss(actor):
        return -jnp.mean(q_value(state.critic[0], batch.obs, policy(actor, batch.obs, cfg)))

    value, grads = jax.value_and_grad(loss)(state.actor)
    updates, actor_opt = _optimizer(cfg).update(grads, state.actor_opt, state.actor)
    actor = optax.apply_updates(state.actor, updates)
    state = state._replace(
        actor=actor,
        actor_opt=actor_opt,
        actor_target=polyak(state.actor_target, actor, cfg.tau),
        critic_target=polyak(state.critic_target, state.critic, cfg.tau),
    )
    return state, {"actor_loss": value}


def update(
    key: jax.Array, state: TD3State, batch: Transition, policy_step: jax.Array | bool, cfg: Config
) -> tuple[TD3State, dict]:
    """A critic step on ``batch`` (leaves ``[B, ...]``), then where ``policy_step`` (a Python bool: chosen
    at trace time; an array: ``lax.cond``) an actor step and the target updates. Returns ``(state, info)``
    with ``critic_loss`` and ``actor_loss`` (0 where no actor step ran)."""
    state, info = critic_update(key, state, batch, cfg)

    def with_actor(s):
        return actor_update(s, batch, cfg)

    def without(s):
        return s, {"actor_loss": jnp.zeros(())}

    if isinstance(policy_step, bool):
        state, actor_info = (with_actor if policy_step else without)(state)
    else:
        state, actor_info = jax.lax.cond(policy_step, with_actor, without, state)
    return state, {**info, **actor_info}
