"""Pieces shared by the TD3 and PPO baselines: envs, the oracle reference, per-episode curves.

Runner contract (docs/architecture.md, "Iterations and per-episode metrics"): the runner's unit
``episode(carry, cfg)`` is one training *iteration* (TD3: one Reacher episode of 50 env steps and
their updates; PPO: one rollout of ``num_steps`` env steps and its update). Every iteration emits
``episode_return [K]`` and ``episode_done [K]``: the returns of the episodes that ended inside it,
in order, in the first slots, and a mask of those slots (TD3: ``K = 1``, always ended).
:func:`per_episode` turns ``[seeds, iterations, K]`` into ``[seeds, episodes]`` curves.

Regret is against the oracle's mean return over the initial-state distribution, the setting
``oracle_mean_return`` (default ``reacher_common.ORACLE_MEAN_RETURN``, shared with the LaPSRL Reacher).
"""

from __future__ import annotations

import functools

import jax
import numpy as np

from lapsrl_mjx.experiments.base import Panel
from lapsrl_mjx.stats import summary_se

ENVS = ("reacher", "point_mass", "pendulum")
EPISODE_LENGTH = 50  # Reacher-v5's time limit (and the point mass's)
# each env's episode length and action box (both fixed by the env, not settings of a run)
EPISODE_LENGTHS = {"reacher": EPISODE_LENGTH, "point_mass": EPISODE_LENGTH, "pendulum": 200}
ACTION_BOXES = {"reacher": (-1.0, 1.0), "point_mass": (-1.0, 1.0), "pendulum": (-2.0, 2.0)}
SUMMARY_WINDOW = 100  # episodes averaged for the summary's final figures


@functools.lru_cache(maxsize=2)
def environment(name: str):
    """The env named ``name`` (the MJX Reacher is compiled once per process and shared).

    Built under ``jax.ensure_compile_time_eval``: the first call may come while the runner traces
    ``init`` (``eval_shape``), and the model's arrays must be concrete, not values of that trace.
    """
    if name == "reacher":
        from lapsrl_mjx.experiments import reacher_oracle

        with jax.ensure_compile_time_eval():
            return reacher_oracle.environment()
    if name == "point_mass":
        from lapsrl_mjx.envs.point_mass import PointMass

        return PointMass()
    if name == "pendulum":
        from lapsrl_mjx.envs.pendulum import Pendulum

        return Pendulum()
    raise ValueError(f"unknown env {name!r}; known: {', '.join(ENVS)}")


def environment_record(cfg) -> dict:
    """``summary.json``'s record of the env's build (the MJX Reacher's mass-matrix layout; none for the
    point mass)."""
    from lapsrl_mjx.experiments import reacher_common

    return reacher_common.environment_record() if cfg.env == "reacher" else {}


def episode_length(env) -> int:
    """The env's time limit (its params' ``max_steps``)."""
    return int(env.default_params().max_steps)


def per_episode(metrics: dict[str, np.ndarray]) -> np.ndarray:
    """``[seeds, episodes]`` returns of the episodes that ended, in order (cut to the shortest seed)."""
    ret, done = np.asarray(metrics["episode_return"]), np.asarray(metrics["episode_done"], bool)
    rows = [r[d] for r, d in zip(ret.reshape(ret.shape[0], -1), done.reshape(done.shape[0], -1), strict=True)]
    n = min(len(r) for r in rows)
    return np.stack([r[:n] for r in rows])


def episode_metrics(metrics: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The experiments' per-episode view (``Experiment.per_episode``): ``{"return": [seeds, episodes]}``."""
    return {"return": per_episode(metrics).astype(np.float64)}


def panels(metrics: dict[str, np.ndarray], cfg) -> list[Panel]:
    returns = per_episode(metrics)
    regret = cfg.oracle_mean_return - returns
    x = np.arange(returns.shape[1]) + 1
    return [
        Panel("Episode return", "return", "episode", returns, x),
        Panel("Regret per episode (vs the iCEM oracle's mean)", "regret", "episode", regret, x),
        Panel("Cumulative regret", "cumulative regret", "episode", np.cumsum(regret, 1), x),
    ]


def summary(metrics: dict[str, np.ndarray], cfg, steps_per_iteration: int) -> dict[str, float]:
    returns = per_episode(metrics)
    last = returns[:, -SUMMARY_WINDOW:].mean(1)  # per seed

    return {
        "episodes": float(returns.shape[1]),
        "env steps per seed": float(metrics["episode_return"].shape[1] * steps_per_iteration),
        f"return (last {SUMMARY_WINDOW} episodes)": float(last.mean()),
        "s.e.": summary_se(last),
        f"regret (last {SUMMARY_WINDOW} episodes)": float(cfg.oracle_mean_return - last.mean()),
        "first-episode return": float(returns[:, 0].mean()),
        "oracle return": float(cfg.oracle_mean_return),
    }
