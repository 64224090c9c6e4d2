"""The Pendulum oracle: iCEM in the true dynamics (``envs/pendulum.py``) from each episode's reset state.

The same reset keys as ``experiments/pendulum.py`` (``keys.reset_key``), so an agent's return and the
oracle's pair into a same-state regret; the planner's settings are the agent's (``planner`` part).

Metrics per episode: ``return``, ``rewards [T]``, ``planned_return``, ``init_state [2]``, ``final_cos``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx import settings
from lapsrl_mjx.envs import pendulum as pendulum_env
from lapsrl_mjx.experiments import keys, pendulum
from lapsrl_mjx.experiments.base import Experiment, Panel
from lapsrl_mjx.planners import icem
from lapsrl_mjx.stats import summary_se


@dataclasses.dataclass(frozen=True)
class Config:
    """The oracle's episodes, their length and the iCEM settings (the LaPSRL Pendulum's defaults)."""

    episodes: int = field(default=30, metadata=settings.POSITIVE)
    episode_length: int = field(default=pendulum.EPISODE_LENGTH, metadata={"range": (1, 1000)})
    planner: icem.ICEMSettings = field(default_factory=lambda: pendulum.Config().planner)

    def __post_init__(self):
        settings.check(self)


class Carry(NamedTuple):
    seed_key: jax.Array  # the runner's key of this seed (the reset stream)
    key: jax.Array  # the planner's stream
    episode: jax.Array  # int32, episodes done


def init(key: jax.Array, cfg: Config) -> Carry:
    del cfg
    return Carry(key, keys.carried_key(key), jnp.zeros((), jnp.int32))


def episode(carry: Carry, cfg: Config) -> tuple[Carry, dict]:
    env = pendulum.environment()
    params = env.default_params()
    planner_cfg = cfg.planner.config(env.action_low, env.action_high)
    key, k_run = jax.random.split(carry.key)
    state0, _ = env.reset(keys.reset_key(carry.seed_key, carry.episode), params)

    def true_step(s, a):
        return pendulum_env.dynamics(s, a, params)

    def reward(s, a, s_next):
        return pendulum_env.reward(s, a, params)

    def body(c, k):
        state, planner = c
        action, planner, info = icem.plan(k, planner, state.vector, true_step, reward, planner_cfg)
        out = env.step(state, action, params)
        return (out.state, planner), (out.reward, info["planned_return"])

    carry0 = (state0, icem.init(planner_cfg))
    (final, _), (rewards, planned) = jax.lax.scan(body, carry0, jax.random.split(k_run, cfg.episode_length))
    metrics = {
        "return": rewards.sum(),
        "rewards": rewards,
        "planned_return": planned.mean(),
        "init_state": state0.vector,
        "final_cos": jnp.cos(final.vector[0]),
    }
    return Carry(carry.seed_key, key, carry.episode + 1), metrics


def panels(metrics: dict[str, np.ndarray], cfg: Config) -> list[Panel]:
    x = np.arange(metrics["return"].shape[1]) + 1
    return [Panel("iCEM oracle (true dynamics)", "episode return", "episode", metrics["return"], x)]


def summary(metrics: dict[str, np.ndarray], cfg: Config) -> dict[str, float]:
    ret = metrics["return"].astype(np.float64)
    return {
        "oracle return": float(ret.mean()),
        "s.e.": summary_se(ret.mean(1)),
        "upright at the end (share)": float((metrics["final_cos"] > 0.95).mean()),
    }


EXPERIMENT = Experiment("pendulum_oracle", Config, init, episode, panels, summary)

TINY = {"episodes": 2, "episode_length": 8, "horizon": 3, "iterations": 2, "population": 8, "elites": 2}
