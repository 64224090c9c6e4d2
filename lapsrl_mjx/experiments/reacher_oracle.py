"""The Reacher oracle: iCEM planning in the true MJX dynamics (paper section "Continuous MDPs").

Each episode resets MJX Reacher-v5 from the carried key and runs ``episode_length`` steps; every
step iCEM (``planners/icem.py``, the paper's 8 iterations, 48 trajectories, 5 elites, deterministic
rollouts) plans from the simulator's own state with the simulator's own dynamics and reward and the
first action is executed. Its return is the reference return of that initial state: later,
per-episode regret = oracle return - agent return on the same initial states, so the initial
``qpos``/``qvel`` (target = ``qpos[2:]``) are recorded; ``Reacher.state_from_qpos_qvel`` rebuilds the
state. A uniformly random policy is run from the same initial state for comparison.

Metrics per episode: ``return``, ``rewards [T]``, ``random_return``, ``planned_return`` (mean over
steps of the return iCEM expected over its horizon), ``final_distance`` (fingertip to target after
the last step), ``init_qpos [4]``, ``init_qvel [4]``.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx.experiments.base import Experiment, Panel
from lapsrl_mjx.planners import icem

# Gymnasium's registered reward threshold for Reacher-v5 ("solved" when the mean return exceeds it).
SOLVED_THRESHOLD = -3.75
POSITIVE = {"range": (1, None)}


@dataclasses.dataclass(frozen=True)
class Config:
    """One variant of the oracle run: episode length and every iCEM setting."""

    episodes: int = field(default=3, metadata=POSITIVE)
    episode_length: int = field(default=50, metadata=POSITIVE)  # Reacher-v5's time limit
    horizon: int = field(default=30, metadata={"range": (2, None)})
    iterations: int = field(default=8, metadata=POSITIVE)
    population: int = field(default=48, metadata={"range": (4, None)})
    elites: int = field(default=5, metadata={"range": (2, None)})
    gamma: float = field(default=1.25, metadata={"range": (1.0, None)})
    beta: float = field(default=2.0, metadata={"range": (0.0, None)})
    keep_fraction: float = field(default=0.3, metadata={"range": (0.0, 1.0)})
    alpha: float = field(default=0.1, metadata={"range": (0.0, 0.999)})
    init_std: float = field(default=0.5, metadata={"range": (1e-6, None)})

    def planner(self) -> icem.ICEMConfig:
        return icem.ICEMConfig(
            action_dim=2,
            horizon=self.horizon,
            iterations=self.iterations,
            population=self.population,
            elites=self.elites,
            gamma=self.gamma,
            beta=self.beta,
            keep_fraction=self.keep_fraction,
            alpha=self.alpha,
            init_std=self.init_std,
            action_low=-1.0,
            action_high=1.0,
        )


@functools.lru_cache(maxsize=1)
def environment():
    """The MJX Reacher (its model is compiled once per process) with the env's default solver."""
    from lapsrl_mjx.envs.reacher import Reacher

    return Reacher()


class Carry(NamedTuple):
    key: jax.Array
    episode: jax.Array  # int32, episodes done


def init(key: jax.Array, cfg: Config) -> Carry:
    del cfg
    return Carry(key, jnp.zeros((), jnp.int32))


def oracle_rollout(key: jax.Array, state, cfg: Config):
    """Plan-and-execute from ``state`` for ``cfg.episode_length`` steps in the true dynamics.

    Returns:
        ``(rewards [T], planned_returns [T], final_state)``.
    """
    env = environment()
    params = env.default_params()
    planner_cfg = cfg.planner()

    def reward(s, a, s_next):
        return env.reward(s, a, s_next, params)

    def step(carry, k):
        s, planner = carry
        # PLAN in the simulator itself
        action, planner, info = icem.plan(k, planner, s, env.dynamics, reward, planner_cfg)
        # ACT
        out = env.step(s, action, params)
        return (out.state, planner), (out.reward, info["planned_return"])

    keys = jax.random.split(key, cfg.episode_length)
    (final, _), (rewards, planned) = jax.lax.scan(step, (state, icem.init(planner_cfg)), keys)
    return rewards, planned, final


def random_rollout(key: jax.Array, state, cfg: Config) -> jax.Array:
    """Rewards ``[T]`` of uniformly random actions in ``[-1, 1]^2`` from ``state``."""
    env = environment()
    params = env.default_params()
    actions = jax.random.uniform(key, (cfg.episode_length, 2), minval=-1.0, maxval=1.0)

    def step(s, a):
        out = env.step(s, a, params)
        return out.state, out.reward

    return jax.lax.scan(step, state, actions)[1]


def episode(carry: Carry, cfg: Config) -> tuple[Carry, dict[str, jax.Array]]:
    env = environment()
    key, k_reset, k_plan, k_random = jax.random.split(carry.key, 4)
    # RESET from the carried key (recorded, so that agents can be scored on the same initial states)
    state0, _ = env.reset(k_reset, env.default_params())
    # ORACLE and RANDOM from the same initial state
    rewards, planned, final = oracle_rollout(k_plan, state0, cfg)
    random_rewards = random_rollout(k_random, state0, cfg)
    metrics = {
        "return": rewards.sum(),
        "rewards": rewards,
        "random_return": random_rewards.sum(),
        "planned_return": planned.mean(),
        "final_distance": jnp.linalg.norm(final.tip_minus_target),
        "init_qpos": state0.qpos,
        "init_qvel": state0.qvel,
    }
    return Carry(key, carry.episode + 1), metrics


def panels(metrics: dict[str, np.ndarray], cfg: Config) -> list[Panel]:
    x = np.arange(metrics["return"].shape[1]) + 1
    steps = np.arange(metrics["rewards"].shape[2]) + 1
    return [
        Panel("iCEM oracle (true dynamics)", "episode return", "episode", metrics["return"], x),
        Panel("Random policy (same initial states)", "episode return", "episode", metrics["random_return"], x),
        Panel("Oracle reward per step", "reward (mean over episodes)", "step", metrics["rewards"].mean(1), steps),
    ]


def summary(metrics: dict[str, np.ndarray], cfg: Config) -> dict[str, float]:
    ret, rnd = metrics["return"], metrics["random_return"]
    n = ret.size

    def se(a):
        return float(a.std(ddof=1) / np.sqrt(a.size)) if a.size > 1 else float("nan")

    return {
        "oracle return": float(ret.mean()),
        "s.e.": se(ret),
        "random return": float(rnd.mean()),
        "random s.e.": se(rnd),
        "solved threshold": SOLVED_THRESHOLD,
        "episodes above threshold (share)": float((ret > SOLVED_THRESHOLD).sum() / n),
        "final distance": float(metrics["final_distance"].mean()),
    }


EXPERIMENT = Experiment("reacher_oracle", Config, init, episode, panels, summary)
