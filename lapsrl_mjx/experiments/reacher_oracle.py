"""The Reacher oracle: iCEM planning in the true MJX dynamics (paper section "Continuous MDPs").

Each episode resets MJX Reacher-v5 from ``keys.reset_key(seed_key, episode)``, the initial state every
Reacher agent of the same base seed meets, and iCEM (``icem.ICEMSettings``) plans every step from the
simulator's own state with its own dynamics and reward. Its return is the reference of that initial state:
:func:`regret_vs_oracle` pairs an agent's result with this experiment's (checking the recorded initial
``qpos``/``qvel``). A uniformly random policy runs from the same state for comparison.

Metrics per episode: ``return``, ``rewards [T]``, ``random_return``, ``planned_return`` (mean over
steps of the return iCEM expected over its horizon), ``final_distance`` (fingertip to target after
the last step), ``init_qpos [4]``, ``init_qvel [4]``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx import settings
from lapsrl_mjx.experiments import keys, reacher_common
from lapsrl_mjx.experiments.base import Experiment, Panel
from lapsrl_mjx.planners import icem
from lapsrl_mjx.stats import summary_se

# Gymnasium's registered reward threshold for Reacher-v5 ("solved" when the mean return exceeds it).
SOLVED_THRESHOLD = -3.75


@dataclasses.dataclass(frozen=True)
class Config:
    """One variant of the oracle run: episodes, their length and the iCEM settings (the ``planner``
    part, shared with the LaPSRL Reacher experiment)."""

    episodes: int = field(default=3, metadata=settings.POSITIVE)
    episode_length: int = field(default=reacher_common.EPISODE_LENGTH, metadata={"range": (1, 1000)})
    planner: icem.ICEMSettings = field(default_factory=icem.ICEMSettings)

    def __post_init__(self):
        settings.check(self)


def environment():
    """The MJX Reacher shared by the Reacher experiments (``reacher_common.environment``)."""
    return reacher_common.environment()


class Carry(NamedTuple):
    seed_key: jax.Array  # the runner's key of this seed (the reset stream is derived from it)
    key: jax.Array  # the planner's and random policy's stream
    episode: jax.Array  # int32, episodes done


def init(key: jax.Array, cfg: Config) -> Carry:
    del cfg
    return Carry(key, keys.carried_key(key), jnp.zeros((), jnp.int32))


def rollouts(key: jax.Array, state, cfg: Config):
    """The oracle and the random policy from the same ``state``, ``cfg.episode_length`` steps each.

    The two executed transitions are one ``env.step`` vmapped over two states, so the MJX step is
    compiled twice (once in the planner's rollout, once here), not three times.

    Returns:
        ``(oracle rewards [T], random rewards [T], planned returns [T], oracle's final state)``.
    """
    env = environment()
    params = env.default_params()
    planner_cfg = cfg.planner.config(env.action_low, env.action_high)
    step_both = jax.vmap(env.step, in_axes=(0, 0, None))
    low, high = jnp.asarray(env.action_low), jnp.asarray(env.action_high)

    def reward(s, a, s_next):
        return env.reward(s, a, s_next, params)

    def step(carry, k):
        oracle, rand, planner = carry
        k_plan, k_rand = jax.random.split(k)
        # PLAN in the simulator itself, from the oracle's state
        action, planner, info = icem.plan(k_plan, planner, oracle, env.dynamics, reward, planner_cfg)
        random_action = jax.random.uniform(k_rand, (2,), minval=low, maxval=high)
        # ACT: both policies, one batched env step
        states = jax.tree.map(lambda a, b: jnp.stack([a, b]), oracle, rand)
        out = step_both(states, jnp.stack([action, random_action]), params)
        oracle, rand = (jax.tree.map(lambda x, i=i: x[i], out.state) for i in (0, 1))
        return (oracle, rand, planner), (out.reward, info["planned_return"])

    keys = jax.random.split(key, cfg.episode_length)
    carry0 = (state, state, icem.init(planner_cfg))
    (final, _, _), (rewards, planned) = jax.lax.scan(step, carry0, keys)
    return rewards[:, 0], rewards[:, 1], planned, final


# Episodes of a chunk planned at once (independent_episodes): 10 x 50 seeds x 48 sequences a rollout batch
PARALLEL_EPISODES = 10


def _one_episode(
    seed_key: jax.Array, k_run: jax.Array, index: jax.Array, cfg: Config
) -> dict[str, jax.Array]:
    """Episode ``index`` (0-based) of the seed keyed ``seed_key``, its planner and random policy keyed
    ``k_run``: its metrics."""
    env = environment()
    # RESET from the shared per-episode key: every Reacher agent of this seed meets this state
    state0, _ = env.reset(keys.reset_key(seed_key, index), env.default_params())
    # ORACLE and RANDOM from the same initial state
    rewards, random_rewards, planned, final = rollouts(k_run, state0, cfg)
    return {
        "return": rewards.sum(),
        "rewards": rewards,
        "random_return": random_rewards.sum(),
        "planned_return": planned.mean(),
        "final_distance": jnp.linalg.norm(final.tip_minus_target),
        "init_qpos": state0.qpos,
        "init_qvel": state0.qvel,
    }


def episode(carry: Carry, cfg: Config) -> tuple[Carry, dict[str, jax.Array]]:
    key, k_run = jax.random.split(carry.key)
    return Carry(carry.seed_key, key, carry.episode + 1), _one_episode(
        carry.seed_key, k_run, carry.episode, cfg
    )


def group_size(length: int, most: int = PARALLEL_EPISODES) -> int:
    """The largest divisor of ``length`` that is at most ``most``: episodes run at once."""
    return max(g for g in range(1, min(length, most) + 1) if length % g == 0)


def independent_episodes(carry: Carry, cfg: Config, length: int) -> tuple[Carry, dict[str, jax.Array]]:
    """``length`` episodes of one seed, what as many calls of :func:`episode` give: their keys drawn as
    those calls draw them, then the episodes in groups of :func:`group_size`, each group at once (a vmap:
    the planner's rollouts of every episode of a group in one batch)."""

    def split(key, _):
        key, k_run = jax.random.split(key)
        return key, k_run

    key, k_runs = jax.lax.scan(split, carry.key, None, length=length)
    index = carry.episode + jnp.arange(length, dtype=carry.episode.dtype)
    g = group_size(length)

    def group(_, xs):
        return None, jax.vmap(lambda k, i: _one_episode(carry.seed_key, k, i, cfg))(*xs)

    xs = (k_runs.reshape(length // g, g), index.reshape(length // g, g))
    _, metrics = jax.lax.scan(group, None, xs)
    metrics = jax.tree.map(lambda m: m.reshape(length, *m.shape[2:]), metrics)
    return Carry(carry.seed_key, key, carry.episode + length), metrics


def panels(metrics: dict[str, np.ndarray], cfg: Config) -> list[Panel]:
    x = np.arange(metrics["return"].shape[1]) + 1
    steps = np.arange(metrics["rewards"].shape[2]) + 1
    return [
        Panel("iCEM oracle (true dynamics)", "episode return", "episode", metrics["return"], x),
        Panel(
            "Random policy (same initial states)", "episode return", "episode", metrics["random_return"], x
        ),
        Panel(
            "Oracle reward per step", "reward (mean over episodes)", "step", metrics["rewards"].mean(1), steps
        ),
    ]


def summary(metrics: dict[str, np.ndarray], cfg: Config) -> dict[str, float]:
    ret, rnd = metrics["return"], metrics["random_return"]
    n = ret.size

    return {
        "oracle return": float(ret.mean()),
        "s.e.": summary_se(ret),
        "random return": float(rnd.mean()),
        "random s.e.": summary_se(rnd),
        "solved threshold": SOLVED_THRESHOLD,
        "episodes above threshold (share)": float((ret > SOLVED_THRESHOLD).sum() / n),
        "final distance": float(metrics["final_distance"].mean()),
    }


def regret_vs_oracle(
    metrics: dict[str, np.ndarray],
    oracle: dict[str, np.ndarray],
    seeds: np.ndarray | None = None,
    states: tuple[str, ...] = ("init_qpos", "init_qvel"),
) -> np.ndarray:
    """Per-episode regret ``[seeds, episodes]`` = oracle return - agent return on the same initial states.

    ``oracle`` is a ``reacher_oracle`` result (``metrics.npz``) of the same base seed with at least as
    many seeds and episodes (or another oracle's, e.g. ``pendulum_oracle``'s, with its ``states``: the
    metrics of each episode's initial state). ``seeds``: the index in the whole run of each of the agent's
    rows (a seed slice's, ``lapsrl_mjx/slices.py``); default ``0 .. S-1``. Raises ``ValueError`` if the
    initial states differ.
    """
    s, e = metrics["return"].shape
    rows = np.arange(s) if seeds is None else np.asarray(seeds, np.int64)
    if rows.shape != (s,):
        raise ValueError(f"{rows.shape[0]} seed indices for {s} agent seeds")
    if oracle["return"].shape[0] <= rows.max() or oracle["return"].shape[1] < e:
        raise ValueError(
            f"oracle has {oracle['return'].shape} seeds x episodes, agent needs seeds up to {rows.max()}"
            f" and {e} episodes"
        )
    for k in states:
        if not np.allclose(oracle[k][rows, :e], metrics[k], atol=1e-6):
            raise ValueError(f"{k} differ: the oracle ran other initial states (base seed?)")
    return oracle["return"][rows, :e] - metrics["return"]


EXPERIMENT = Experiment(
    "reacher_oracle",
    Config,
    init,
    episode,
    panels,
    summary,
    environment=reacher_common.environment_record,
    independent_episodes=independent_episodes,
)

# A tiny configuration (Config overrides) for tests/test_contract.py: the planner of
# tests/test_reacher_oracle.py, so that one compile (the session cache) serves both.
TINY = {"episodes": 2, "episode_length": 15, "horizon": 10, "iterations": 3, "population": 16, "elites": 4}
