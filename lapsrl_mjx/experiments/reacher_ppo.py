"""PPO on MJX Reacher-v5, CleanRL's ``ppo_continuous_action.py`` with its wrappers (``agents/ppo.py``).

One env per seed, as CleanRL runs one. The runner's unit is one PPO iteration: a rollout of
``num_steps = 2048`` env steps (about 41 Reacher episodes; the env carries over between
iterations) and its update (10 epochs x 32 minibatches). Each env step is Gymnasium 0.29's
``SyncVectorEnv`` step of CleanRL's wrapper stack: the env gets ``clip(a, -1, 1)``; the raw next
observation updates the observation statistics; the discounted return ``G`` (reset only by a
termination, never on Reacher, as in Gymnasium 0.29's NormalizeReward) updates the return
statistics and scales the reward; at the time limit the env resets at once and the reset
observation updates the observation statistics too (the final observation is dropped: PPO treats
the truncation as done and does not bootstrap through it). The resets of the episodes that can end
in a rollout are drawn once before it (one batched reset instead of one per step). The step size
is annealed over the run's ``episodes`` iterations, as a CleanRL run of ``--total-timesteps
episodes x num_steps``.

Carry: key, agent, both running statistics, ``G``, env state, the normalised observation and done
flag for the next step, the running raw return of the episode in progress, iterations done.
Metrics per iteration: ``episode_return [K]`` and ``episode_done [K]`` (``K = num_steps // 50 + 1``
slots, the returns of the episodes that ended in the rollout, raw rewards as
RecordEpisodeStatistics sees them; the contract of ``experiments/reacher_rl.py``), ``episodes_ended``,
``learning_rate``, ``pg_loss``, ``v_loss``, ``approx_kl``, ``clipfrac``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx.agents import ppo
from lapsrl_mjx.experiments import reacher_common, reacher_rl
from lapsrl_mjx.experiments.base import Experiment


@dataclasses.dataclass(frozen=True)
class Config(ppo.Config):
    """CleanRL's PPO settings (``ppo.Config``) and the run's.

    Attributes:
        episodes: PPO iterations per seed (the runner fills it; ``num_steps`` env steps each).
        env: ``"reacher"`` (MJX Reacher-v5) or ``"point_mass"`` (the tests' tiny task).
        oracle_mean_return: the reference of the regret (``reacher_common.ORACLE_MEAN_RETURN``).
    """

    episodes: int = field(default=2, metadata={"range": (1, None)})
    env: str = field(default="reacher", metadata={"choices": ("reacher", "point_mass")})
    oracle_mean_return: float = field(
        default=reacher_common.ORACLE_MEAN_RETURN, metadata={"legacy": "oracle_return"}
    )

    @property
    def slots(self) -> int:
        """Episodes that can end inside one rollout: ``num_steps // 50 + 1``."""
        return self.num_steps // reacher_rl.EPISODE_LENGTH + 1


ACTION_LOW, ACTION_HIGH = -1.0, 1.0  # both envs' action box (ClipAction)


class Carry(NamedTuple):
    key: jax.Array
    agent: ppo.PPOState
    obs_rms: ppo.RunningMeanStd
    ret_rms: ppo.RunningMeanStd
    discounted_return: jax.Array  # [] NormalizeReward's G
    env_state: object
    obs: jax.Array  # [obs_dim] normalised observation for the next step
    done: jax.Array  # [] float, 1 if obs starts a new episode
    episode_return: jax.Array  # [] raw return of the episode in progress
    iteration: jax.Array  # int32, iterations done


def init(key: jax.Array, cfg: Config) -> Carry:
    env = reacher_rl.environment(cfg.env)
    key, k_agent, k_reset = jax.random.split(key, 3)
    env_state, raw = env.reset(k_reset, env.default_params())
    obs_rms = ppo.rms_update(ppo.rms_init((env.obs_dim,)), raw[None])
    zero = jnp.zeros(())
    return Carry(
        key=key,
        agent=ppo.init(k_agent, env.obs_dim, env.action_dim, cfg),
        obs_rms=obs_rms,
        ret_rms=ppo.rms_init(),
        discounted_return=zero,
        env_state=env_state,
        obs=ppo.normalize_obs(obs_rms, raw, cfg),
        done=zero,
        episode_return=zero,
        iteration=jnp.zeros((), jnp.int32),
    )


def _where(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def rollout(key: jax.Array, carry: Carry, cfg: Config):
    """``num_steps`` wrapped env steps with the current policy.

    Returns ``(carry, batch_parts, episode_returns [K], episodes_ended)`` where ``batch_parts`` holds
    ``obs, done, action, log_prob, value, reward`` (leaves ``[T, ...]``, rewards normalised).
    """
    env = reacher_rl.environment(cfg.env)
    params = env.default_params()
    agent_params = carry.agent.params
    k_slots = cfg.slots

    # the resets of the (at most K) episodes that end in this rollout, drawn once up front
    key, k_resets = jax.random.split(key)
    reset_states, reset_raws = jax.vmap(env.reset, in_axes=(0, None))(
        jax.random.split(k_resets, k_slots), params
    )

    def step(c, k_act):
        (env_state, obs, done, obs_rms, ret_rms, g, ep_ret, count, ep_returns) = c
        # ACT (the unclipped sample is what PPO learns from; the env gets it clipped)
        action, logp, v = ppo.act(k_act, agent_params, obs)
        out = env.step(env_state, jnp.clip(action, ACTION_LOW, ACTION_HIGH), params)
        # WRAPPERS: NormalizeObservation on the raw next obs, NormalizeReward on G, then the clips
        obs_rms = ppo.rms_update(obs_rms, out.obs[None])
        g = g * cfg.gamma * (1.0 - out.terminated.astype(jnp.float32)) + out.reward
        ret_rms = ppo.rms_update(ret_rms, g[None])
        reward = ppo.scale_reward(ret_rms, out.reward, cfg)
        # EPISODE END: termination or truncation; reset at once (its obs updates the statistics)
        new_done = out.terminated | out.truncated
        ep_ret = ep_ret + out.reward
        slot = jnp.minimum(count, k_slots - 1)
        reset_state = jax.tree.map(lambda x: x[slot], reset_states)
        reset_raw = reset_raws[slot]
        obs_rms = _where(new_done, ppo.rms_update(obs_rms, reset_raw[None]), obs_rms)
        env_state = _where(new_done, reset_state, out.state)
        next_obs = ppo.normalize_obs(obs_rms, jnp.where(new_done, reset_raw, out.obs), cfg)
        ep_returns = ep_returns.at[jnp.where(new_done, count, k_slots)].set(ep_ret, mode="drop")
        count = count + new_done.astype(jnp.int32)
        ep_ret = jnp.where(new_done, 0.0, ep_ret)
        c = (
            env_state,
            next_obs,
            new_done.astype(jnp.float32),
            obs_rms,
            ret_rms,
            g,
            ep_ret,
            count,
            ep_returns,
        )
        return c, (obs, done, action, logp, v, reward)

    c0 = (
        carry.env_state,
        carry.obs,
        carry.done,
        carry.obs_rms,
        carry.ret_rms,
        carry.discounted_return,
        carry.episode_return,
        jnp.zeros((), jnp.int32),
        jnp.zeros((k_slots,)),
    )
    c, parts = jax.lax.scan(step, c0, jax.random.split(key, cfg.num_steps))
    env_state, obs, done, obs_rms, ret_rms, g, ep_ret, count, ep_returns = c
    carry = carry._replace(
        env_state=env_state,
        obs=obs,
        done=done,
        obs_rms=obs_rms,
        ret_rms=ret_rms,
        discounted_return=g,
        episode_return=ep_ret,
    )
    return carry, parts, ep_returns, count


def episode(carry: Carry, cfg: Config) -> tuple[Carry, dict[str, jax.Array]]:
    key, k_roll, k_update = jax.random.split(carry.key, 3)
    lr = ppo.learning_rate(carry.iteration + 1, cfg.episodes, cfg)
    # ROLLOUT
    carry, (obs, dones, actions, logps, values, rewards), ep_returns, count = rollout(k_roll, carry, cfg)
    # ADVANTAGES (done = termination or truncation: no bootstrap through the time limit)
    next_value = ppo.value(carry.agent.params, carry.obs)
    adv, ret = ppo.gae(rewards, values, dones, next_value, carry.done, cfg.gamma, cfg.gae_lambda)
    # UPDATE
    batch = ppo.Batch(obs, actions, logps, values, adv, ret)
    agent, info = ppo.update(k_update, carry.agent, batch, lr, cfg)
    metrics = {
        "episode_return": ep_returns,
        "episode_done": jnp.arange(cfg.slots) < count,
        "episodes_ended": count,
        "learning_rate": lr,
        **info,
    }
    return carry._replace(key=key, agent=agent, iteration=carry.iteration + 1), metrics


def panels(metrics: dict[str, np.ndarray], cfg: Config):
    return reacher_rl.panels(metrics, cfg)


def summary(metrics: dict[str, np.ndarray], cfg: Config) -> dict[str, float]:
    return reacher_rl.summary(metrics, cfg, cfg.num_steps)


EXPERIMENT = Experiment(
    "reacher_ppo",
    Config,
    init,
    episode,
    panels,
    summary,
    reacher_rl.episode_metrics,
    reacher_rl.environment_record,
)

# The contract test's smallest run (tests/test_contract.py): MJX Reacher, whose state carries over
# between iterations (so it round-trips through the checkpoint), 64-step rollouts (the settings of
# tests/test_reacher_baselines.py's MJX smoke test: the same program, compiled once a session).
TINY = {
    "episodes": 2,
    "env": "reacher",
    "hidden": 8,
    "num_steps": 64,
    "num_minibatches": 2,
    "update_epochs": 1,
}
