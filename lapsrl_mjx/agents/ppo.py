"""PPO (Schulman et al. 2017) with the settings and wrappers of CleanRL's ``ppo_continuous_action.py``.

Pure functions, keys first; the caller runs the env loop (``experiments/reacher_ppo.py``). What
CleanRL does, setting by setting (its ``Args`` and ``make_env``):

* actor mean ``obs -> 64 -> 64 -> action`` and critic ``obs -> 64 -> 64 -> 1`` (tanh), orthogonal
  weights with gain ``sqrt(2)`` (last layer: 0.01 for the actor, 1 for the critic), zero biases
  (``models/mlp.py`` scheme ``"orthogonal"``); a state-independent log-std starting at 0;
* one Adam (eps 1e-5) over all parameters, the global gradient norm clipped at 0.5, the step size
  annealed linearly to 0 over the run (``learning_rate(iteration)``);
* ``num_steps = 2048`` env steps per rollout, GAE (gamma 0.99, lambda 0.95) with ``done`` the
  termination **or the truncation**: CleanRL's PPO treats a time-limit truncation as an episode end
  and does not bootstrap through it (unlike its TD3), and so does this module;
* 10 epochs of 32 shuffled minibatches; advantages normalised per minibatch (PyTorch's unbiased
  std, ``+ 1e-8``); clipped surrogate (0.2); clipped value loss ``0.5 max((V - R)^2,
  (V_old + clip(V - V_old, -0.2, 0.2) - R)^2)``; entropy 0, value 0.5; no target KL;
* wrappers (Gymnasium 0.29): ClipAction (the env gets ``clip(a, low, high)``, the log-probability is
  of the unclipped sample), NormalizeObservation (running mean/var of every raw observation,
  ``(o - mean) / sqrt(var + 1e-8)``) then a clip at 10, NormalizeReward (running variance of the
  discounted return ``G <- gamma G (1 - terminated) + r``, reward ``r / sqrt(var + 1e-8)``) then a
  clip at 10. The running statistics use Gymnasium's parallel update (:func:`rms_update`, initial
  count 1e-4), in float32 here (float64 there).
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

POSITIVE = {"range": (1, None)}
UNIT = {"range": (0.0, 1.0)}
NONNEG = {"range": (0.0, None)}
LOG_2PI = math.log(2.0 * math.pi)


@dataclasses.dataclass(frozen=True)
class Config:
    """CleanRL's continuous PPO ``Args`` and wrapper constants (defaults are its values).

    Attributes:
        hidden: width of the two hidden layers of actor and critic.
        learning_rate: Adam's initial step size.
        anneal_lr: anneal the step size linearly to 0 over the run's iterations.
        adam_eps: Adam's epsilon (CleanRL: 1e-5).
        num_steps: env steps per rollout (one env).
        gamma: discount (GAE and NormalizeReward).
        gae_lambda: GAE's lambda.
        num_minibatches: minibatches per epoch (must divide ``num_steps``).
        update_epochs: epochs per rollout.
        norm_adv: normalise advantages per minibatch.
        clip_coef: surrogate clip (and value clip).
        clip_vloss: clip the value loss.
        ent_coef: entropy coefficient.
        vf_coef: value-loss coefficient.
        max_grad_norm: global gradient-norm clip.
        obs_clip: clip of the normalised observation.
        reward_clip: clip of the normalised reward.
        norm_epsilon: epsilon inside the normalisers' square roots (Gymnasium: 1e-8).
    """

    hidden: int = field(default=64, metadata=POSITIVE)
    learning_rate: float = field(default=3e-4, metadata=NONNEG)
    anneal_lr: bool = True
    adam_eps: float = field(default=1e-5, metadata={"range": (0.0, 1.0)})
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
    norm_epsilon: float = field(default=1e-8, metadata={"range": (0.0, 1.0)})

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
    """Generalised advantage estimation in CleanRL's layout.

    Args:
        rewards: ``[T]`` reward of step ``t``.
        values: ``[T]`` ``V(obs_t)``.
        dones: ``[T]`` float, 1 where ``obs_t`` is the first observation of a new episode (the
            previous step ended one).
        next_value: ``V`` of the observation after the last step.
        next_done: 1 if the last step ended an episode.
        gamma, lam: discount and GAE lambda.

    Returns:
        ``(advantages [T], returns [T])`` with ``returns = advantages + values``.
    """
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
    """``update_epochs`` epochs of ``num_minibatches`` shuffled minibatches of ``batch`` (``[T, ...]``).

    Returns:
        ``(state, info)``: the last minibatch's ``pg_loss``, ``v_loss``, ``approx_kl`` (what CleanRL
        logs) and the mean ``clipfrac``.
    """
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
