"""TD3 on MJX Reacher-v5, CleanRL's ``td3_continuous_action.py`` setting by setting (``agents/td3.py``).

One env per seed, as CleanRL runs one. The runner's unit is one Reacher episode: reset, then 50 env
steps, each followed by one TD3 update once the global env step exceeds ``learning_starts`` (the
first 25,000 steps, 500 episodes, act uniformly at random). A step's transition stores the
observation the step produced, the final one at the time limit, with ``terminated`` (always 0 on
Reacher), so every target bootstraps. Inside an episode the steps run in blocks of
``policy_delay``: the episode starts on a global step that is a multiple of it (50 is), so the
block's first step is the delayed-policy step (CleanRL's ``global_step % policy_frequency == 0``)
and the actor update is placed there at trace time instead of a ``cond`` that vmap would turn into
computing it on every step.

Carry: key, agent, replay ring buffer, global env step. Metrics per episode: ``episode_return [1]``,
``episode_done [1]`` (the contract of ``experiments/reacher_rl.py``), ``critic_loss`` and
``actor_loss`` (means over the episode's updates; 0 before learning starts).
"""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx.agents import td3
from lapsrl_mjx.data import buffer
from lapsrl_mjx.experiments import reacher_common, reacher_rl
from lapsrl_mjx.experiments.base import Experiment


@dataclasses.dataclass(frozen=True)
class Config(td3.Config):
    """CleanRL's TD3 settings (``td3.Config``) and the run's.

    Attributes:
        episodes: Reacher episodes per seed (the runner fills it; 50 env steps each).
        env: ``"reacher"`` (MJX Reacher-v5), ``"pendulum"`` (Pendulum-v1, ``experiments/pendulum_td3.py``)
            or ``"point_mass"`` (the tests' tiny task).
        oracle_mean_return: the reference of the regret (``reacher_common.ORACLE_MEAN_RETURN``).
    """

    episodes: int = field(default=10, metadata={"range": (1, None)})
    env: str = field(default="reacher", metadata={"choices": reacher_rl.ENVS})
    oracle_mean_return: float = field(
        default=reacher_common.ORACLE_MEAN_RETURN, metadata={"legacy": "oracle_return"}
    )
    # the env's action box: fixed by the env (reacher_rl.ACTION_BOXES), not a setting of the run
    action_low: float = field(default=-1.0, init=False)
    action_high: float = field(default=1.0, init=False)

    def __post_init__(self):
        if self.env in reacher_rl.ACTION_BOXES:  # else the choice check below says so
            low, high = reacher_rl.ACTION_BOXES[self.env]
            object.__setattr__(self, "action_low", low)
            object.__setattr__(self, "action_high", high)
        super().__post_init__()
        length = reacher_rl.EPISODE_LENGTHS.get(self.env, reacher_rl.EPISODE_LENGTH)
        if length % self.policy_delay:
            raise ValueError(f"policy_delay {self.policy_delay} must divide the episode length {length}")


class Carry(NamedTuple):
    key: jax.Array
    agent: td3.TD3State
    buffer: buffer.Ring
    step: jax.Array  # int32, global env steps taken


def init(key: jax.Array, cfg: Config) -> Carry:
    env = reacher_rl.environment(cfg.env)
    key, k_agent = jax.random.split(key)
    agent = td3.init(k_agent, env.obs_dim, env.action_dim, cfg)
    row = td3.Transition(
        jnp.zeros(env.obs_dim),
        jnp.zeros(env.action_dim),
        jnp.zeros(()),
        jnp.zeros(env.obs_dim),
        jnp.zeros(()),
    )
    return Carry(key, agent, buffer.ring_init(row, cfg.buffer_size), jnp.zeros((), jnp.int32))


def train_step(key, agent, buf, env_state, obs, gstep, policy_step: bool, cfg: Config):
    """One env step and, once ``gstep > learning_starts``, one update (CleanRL's loop body).

    Returns ``(agent, buf, env_state, next_obs, reward, info)``.
    """
    env = reacher_rl.environment(cfg.env)
    params = env.default_params()
    k_rand, k_noise, k_sample, k_update = jax.random.split(key, 4)
    # ACT: uniform until learning_starts, then the actor with clipped Gaussian noise
    action = jnp.where(
        gstep < cfg.learning_starts,
        td3.random_action(k_rand, env.action_dim, cfg),
        td3.explore(k_noise, agent, obs, cfg),
    )
    out = env.step(env_state, action, params)
    # STORE the observation the step produced (the final one at the time limit): never masked
    buf = buffer.ring_add(
        buf, td3.Transition(obs, action, out.reward, out.obs, out.terminated.astype(jnp.float32))
    )
    # UPDATE (a select: under vmap a cond would run both branches anyway)
    batch = buffer.sample(k_sample, buf, cfg.batch_size)
    updated, info = td3.update(k_update, agent, batch, policy_step, cfg)
    learn = gstep > cfg.learning_starts
    agent = jax.tree.map(lambda new, old: jnp.where(learn, new, old), updated, agent)
    info = {**{k: jnp.where(learn, v, 0.0) for k, v in info.items()}, "learn": learn.astype(jnp.float32)}
    return agent, buf, out.state, out.obs, out.reward, info


def episode(carry: Carry, cfg: Config) -> tuple[Carry, dict[str, jax.Array]]:
    env = reacher_rl.environment(cfg.env)
    length = reacher_rl.episode_length(env)  # a multiple of policy_delay (Config checks it)
    d = cfg.policy_delay
    key, k_reset, k_run = jax.random.split(carry.key, 3)
    env_state, obs = env.reset(k_reset, env.default_params())

    def block(c, keys):  # policy_delay env steps; the first is the delayed-policy step
        agent, buf, env_state, obs, gstep = c
        rewards, infos = [], []
        for j in range(d):
            agent, buf, env_state, obs, r, info = train_step(
                keys[j], agent, buf, env_state, obs, gstep, j == 0, cfg
            )
            gstep = gstep + 1
            rewards.append(r)
            infos.append(info)
        return (agent, buf, env_state, obs, gstep), (jnp.stack(rewards), infos)

    keys = jax.random.split(k_run, length).reshape(length // d, d)
    c0 = (carry.agent, carry.buffer, env_state, obs, carry.step)
    (agent, buf, _, _, gstep), (rewards, infos) = jax.lax.scan(block, c0, keys)
    learned = jnp.maximum(sum(i["learn"].sum() for i in infos), 1.0)
    actor_steps = jnp.maximum(infos[0]["learn"].sum(), 1.0)
    metrics = {
        "episode_return": rewards.sum()[None],
        "episode_done": jnp.ones((1,), bool),
        "critic_loss": sum(i["critic_loss"].sum() for i in infos) / learned,
        "actor_loss": infos[0]["actor_loss"].sum() / actor_steps,
    }
    return Carry(key, agent, buf, gstep), metrics


def panels(metrics: dict[str, np.ndarray], cfg: Config):
    return reacher_rl.panels(metrics, cfg)


def summary(metrics: dict[str, np.ndarray], cfg: Config) -> dict[str, float]:
    length = reacher_rl.episode_length(reacher_rl.environment(cfg.env))
    return reacher_rl.summary(metrics, cfg, length)


EXPERIMENT = Experiment(
    "reacher_td3",
    Config,
    init,
    episode,
    panels,
    summary,
    reacher_rl.episode_metrics,
    reacher_rl.environment_record,
)

# The contract test's smallest run (tests/test_contract.py) on the MJX Reacher: learning starts inside the
# first episode. The same file's MJX smoke test runs the same program (one compile serves both).
TINY = {
    "episodes": 2,
    "env": "reacher",
    "hidden": 8,
    "buffer_size": 200,
    "batch_size": 8,
    "learning_starts": 20,
}
