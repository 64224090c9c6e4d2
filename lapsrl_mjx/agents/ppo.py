"""PPO (Schulman et al. 2017) with the settings and wrappers of CleanRL's ``ppo_continuous_action.py``
(its ``Args`` are :class:`Config`'s defaults; docs/experiments.md lists them).

Pure functions, keys first; the caller runs the env loop (``experiments/reacher_ppo.py``). As in CleanRL,
GAE's ``done`` is the termination **or the truncation** (no bootstrap through a time limit, unlike its
TD3); the wrappers are Gymnasium 0.29's ClipAction (the log-probability is of the unclipped sample),
NormalizeObservation and NormalizeReward, each followed by a clip, their running statistics in float32
(:func:`rms_update`, Gymnasium's parallel update from a count of 1e-4).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from lapsrl_mjx import settings
from lapsrl_mjx.models import mlp
from lapsrl_mjx.settings import NONNEG, POSITIVE, UNIT

LOG_2PI = math.log(2.0 * math.pi)


@dataclasses.dataclass(frozen=True)
class Config:
    """CleanRL's continuous PPO ``Args`` (its names) and the wrappers' constants: ``obs_clip``,
    ``reward_clip`` and ``norm_epsilon`` (inside the normalisers' square roots); ``num_steps`` is one env's
    rollout, which ``num_minibatches`` must divide."""

    hidden: int = field(default=64, metadata=POSITIVE)
    learning_rate: float = field(default=3e-4, metadata=NONNEG)
    anneal_lr: bool = True
    adam_eps: float = field(default=1e-5, metadata=UNIT)
    num_steps: int = field(default=2048, metadata={"range": (2, None)})
    gamma: float = field(default=0.99, metadata=UNIT)
    gae_lambda: float = field(default=0.95, metadata=UNIT)
    num_minibatches: int = field(default=32, metadata=POSITIVE)
    update_epochs: int = field(default=10, metadata=POSITIVE)
    norm_adv: bool = True
    clip_coef: float = field(default=0.2, metadata=NONNEG)
    clip_vloss: bool = True
    ent_coef: float = field(default=0.0, metadata=NONNEG)
    vf_coef: float = field(default=0.5, metadata=NONNEG)
    max_grad_norm: float = field(default=0.5, metadata={"range": (1e-8, None)})
    obs_clip: float = field(default=10.0, metadata={"range": (1e-8, None)})
    reward_clip: float = field(default=10.0, metadata={"range": (1e-8, None)})
    norm_epsilon: float = field(default=1e-8, metadata=UNIT)

    def __post_init__(self):
        settings.check(self)
        if self.num_steps % self.num_minibatches:
            raise ValueError(f"num_minibatches {self.num_minibatches} must divide num_steps {self.num_steps}")
        if self.num_steps // self.num_minibatches < 2:
            raise ValueError("a minibatch needs at least 2 rows (advantage normalisation)")


# ---------------------------------------------------------------------- running mean / variance
class RunningMeanStd(NamedTuple):
    """Gymnasium's ``RunningMeanStd``: ``mean [...]``, ``var [...]``, ``count []``."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array


def rms_init(shape: tuple[int, ...] = ()) -> RunningMeanStd:
    return RunningMeanStd(jnp.zeros(shape), jnp.ones(shape), jnp.asarray(1e-4, jnp.float32))


def rms_update(rms: RunningMeanStd, x: jax.Array) -> RunningMeanStd:
    """Merge a batch ``x [n, ...]`` (Chan et al.'s parallel update of mean and ``M2``)."""
    n = x.shape[0]
    b_mean, b_var = jnp.mean(x, 0), jnp.var(x, 0)
    delta = b_mean - rms.mean
    total = rms.count + n
    mean = rms.mean + delta * n / total
    m2 = rms.var * rms.count + b_var * n + delta**2 * rms.count * n / total
    return RunningMeanStd(mean, m2 / total, total)


def normalize_obs(rms: RunningMeanStd, obs: jax.Array, cfg: Config) -> jax.Array:
    """NormalizeObservation then the clip: ``clip((obs - mean) / sqrt(var + eps), -c, c)``."""
    return jnp.clip((obs - rms.mean) / jnp.sqrt(rms.var + cfg.norm_epsilon), -cfg.obs_clip, cfg.obs_clip)


def scale_reward(rms: RunningMeanStd, reward: jax.Array, cfg: Config) -> jax.Array:
    """NormalizeReward then the clip: ``clip(r / sqrt(var_G + eps), -c, c)``."""
    return jnp.clip(reward / jnp.sqrt(rms.var + cfg.norm_epsilon), -cfg.reward_clip, cfg.reward_clip)


# ---------------------------------------------------------------------- networks
class Params(NamedTuple):
    actor: mlp.Params
    critic: mlp.Params
    log_std: jax.Array  # [action_dim]


class PPOState(NamedTuple):
    params: Params
    opt: Any


def _optimizer(cfg: Config) -> optax.GradientTransformation:
    """Gradient clip and Adam's scaling; the (annealed) step size is applied in :func:`update`."""
    return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.scale_by_adam(eps=cfg.adam_eps))


def init(key: jax.Array, obs_dim: int, action_dim: int, cfg: Config) -> PPOState:
    k_actor, k_critic = jax.random.split(key)
    h, root2 = cfg.hidden, 2.0**0.5
    params = Params(
        actor=mlp.init(k_actor, (obs_dim, h, h, action_dim), "orthogonal", gains=(root2, root2, 0.01)),
        critic=mlp.init(k_critic, (obs_dim, h, h, 1), "orthogonal", gains=(root2, root2, 1.0)),
        log_std=jnp.zeros((action_dim,)),
    )
    return PPOState(params, _optimizer(cfg).init(params))


def value(params: Params, obs: jax.Array) -> jax.Array:
    """``[..., obs_dim] -> [...]``."""
    return mlp.apply(params.critic, obs, "tanh")[..., 0]


def log_prob(params: Params, obs: jax.Array, action: jax.Array) -> jax.Array:
    """Log-density of ``action`` under the diagonal Gaussian policy, summed over action dims: ``[...]``."""
    mean = mlp.apply(params.actor, obs, "tanh")
    z = (action - mean) * jnp.exp(-params.log_std)
    return jnp.sum(-0.5 * z**2 - params.log_std - 0.5 * LOG_2PI, -1)


def entropy(params: Params) -> jax.Array:
    return jnp.sum(0.5 + 0.5 * LOG_2PI + params.log_std)


def act(key: jax.Array, params: Params, obs: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Sample ``action [action_dim]`` (unclipped); return it with its log-probability and ``V(obs)``."""
    mean = mlp.apply(params.actor, obs, "tanh")
    action = mean + jnp.exp(params.log_std) * jax.random.normal(key, mean.shape)
    return action, log_prob(params, obs, action), value(params, obs)


# ---------------------------------------------------------------------- advantages and losses
def gae(
    rewards: jax.Array,
    values: jax.Array,
    dones: jax.Array,
    next_value: jax.Array,
    next_done: jax.Array,
    gamma: float,
    lam: float,
) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimation in CleanRL's layout: ``rewards``, ``values`` (``V(obs_t)``) and
    ``dones`` ``[T]`` (1 where ``obs_t`` starts a new episode), ``next_value`` and ``next_done`` of the
    observation after the last step. Returns ``(advantages [T], returns [T] = advantages + values)``."""
    next_nonterminal = 1.0 - jnp.append(dones[1:], next_done)
    next_values = jnp.append(values[1:], next_value)
    deltas = rewards + gamma * next_values * next_nonterminal - values

    def back(carry, x):
        delta, nonterminal = x
        carry = delta + gamma * lam * nonterminal * carry
        return carry, carry

    _, adv = jax.lax.scan(back, jnp.zeros(()), (deltas, next_nonterminal), reverse=True)
    return adv, adv + values


class Batch(NamedTuple):
    """A rollout (leaves ``[T, ...]``) or a minibatch of it."""

    obs: jax.Array  # [.., obs_dim] normalised observations the policy saw
    action: jax.Array  # [.., action_dim] unclipped samples
    log_prob: jax.Array  # [..]
    value: jax.Array  # [..]
    advantage: jax.Array  # [..]
    ret: jax.Array  # [..] advantage + value


def clipped_surrogate(ratio: jax.Array, advantage: jax.Array, clip: float) -> jax.Array:
    """``mean(max(-A ratio, -A clip(ratio, 1 - c, 1 + c)))``."""
    return jnp.mean(jnp.maximum(-advantage * ratio, -advantage * jnp.clip(ratio, 1.0 - clip, 1.0 + clip)))


def loss(params: Params, mb: Batch, cfg: Config) -> tuple[jax.Array, dict]:
    """CleanRL's minibatch loss ``pg - ent_coef entropy + vf_coef v_loss`` and its diagnostics."""
    new_logp = log_prob(params, mb.obs, mb.action)
    logratio = new_logp - mb.log_prob
    ratio = jnp.exp(logratio)
    adv = mb.advantage
    if cfg.norm_adv:
        adv = (adv - adv.mean()) / (jnp.std(adv, ddof=1) + 1e-8)
    pg_loss = clipped_surrogate(ratio, adv, cfg.clip_coef)
    new_v = value(params, mb.obs)
    if cfg.clip_vloss:
        v_clipped = mb.value + jnp.clip(new_v - mb.value, -cfg.clip_coef, cfg.clip_coef)
        v_loss = 0.5 * jnp.mean(jnp.maximum((new_v - mb.ret) ** 2, (v_clipped - mb.ret) ** 2))
    else:
        v_loss = 0.5 * jnp.mean((new_v - mb.ret) ** 2)
    ent = entropy(params)
    total = pg_loss - cfg.ent_coef * ent + cfg.vf_coef * v_loss
    info = {
        "pg_loss": pg_loss,
        "v_loss": v_loss,
        "approx_kl": jnp.mean((ratio - 1.0) - logratio),
        "clipfrac": jnp.mean((jnp.abs(ratio - 1.0) > cfg.clip_coef).astype(jnp.float32)),
    }
    return total, info


def learning_rate(iteration: jax.Array, num_iterations: int, cfg: Config) -> jax.Array:
    """CleanRL's ``lr (1 - (iteration - 1) / num_iterations)`` for ``iteration = 1, 2, ...``."""
    if not cfg.anneal_lr:
        return jnp.asarray(cfg.learning_rate, jnp.float32)
    return cfg.learning_rate * (1.0 - (iteration - 1.0) / num_iterations)


def update(
    key: jax.Array, state: PPOState, batch: Batch, lr: jax.Array, cfg: Config
) -> tuple[PPOState, dict]:
    """``update_epochs`` epochs of ``num_minibatches`` shuffled minibatches of ``batch`` (``[T, ...]``);
    ``info``: the last minibatch's ``pg_loss``, ``v_loss`` and ``approx_kl``, and the mean ``clipfrac``."""
    t = batch.obs.shape[0]
    mb_size = t // cfg.num_minibatches
    opt = _optimizer(cfg)
    grad_fn = jax.grad(loss, has_aux=True)

    def minibatch(state, idx):
        mb = jax.tree.map(lambda x: x[idx], batch)
        grads, info = grad_fn(state.params, mb, cfg)
        updates, opt_state = opt.update(grads, state.opt, state.params)
        params = jax.tree.map(lambda p, u: p - lr * u, state.params, updates)
        return PPOState(params, opt_state), info

    def epoch(state, k):
        perm = jax.random.permutation(k, t).reshape(cfg.num_minibatches, mb_size)
        return jax.lax.scan(minibatch, state, perm)

    state, info = jax.lax.scan(epoch, state, jax.random.split(key, cfg.update_epochs))
    out = {k: v[-1, -1] for k, v in info.items() if k != "clipfrac"}
    out["clipfrac"] = jnp.mean(info["clipfrac"])
    return state, out
