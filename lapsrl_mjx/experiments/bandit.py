"""Experiment 1: the Gaussian two-armed batched bandit (paper Sec. "Experimental Analysis", Fig. 1a).

Arms N(0, 0.5^2) and N(0.1, 0.5^2) (the paper's N(0, 0.25), N(0.1, 0.25) give variances). Each episode
the agent samples both arm means from its posterior (``agent``: ``psrl``, the exact conjugate posterior;
``lapsrl``, SARAH-LD with the Algorithm 3 schedule, chained or from the prior), plays the larger
``pulls_per_episode`` times and adds the rewards to its data.

Metrics: ``regret``, the expected (pseudo-)regret ``pulls * (max_a mu_a - mu_played)``; ``nonfinite``, a
non-finite SARAH-LD sample (the previous one is played); with the Gaussian prior ``posterior_z2``, the
squared Mahalanobis distance of the played sample from the exact posterior (chi^2_2 for exact draws).
"""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx import settings
from lapsrl_mjx.agents import posterior_sampling
from lapsrl_mjx.agents.lapsrl import LaPSRLConfig
from lapsrl_mjx.data import buffer
from lapsrl_mjx.experiments.base import Experiment, Panel
from lapsrl_mjx.models import priors
from lapsrl_mjx.posteriors import gaussian
from lapsrl_mjx.stats import summary_se

NUM_ARMS = 2


@dataclasses.dataclass(frozen=True)
class Config(LaPSRLConfig):
    """One variant of the bandit experiment (agent, prior, schedule, sampler: ``LaPSRLConfig``). Standard
    deviations throughout; the prior's mixture is the paper's 1/2 N(0, 1/4) + 1/2 N(1, 1)."""

    episodes: int = field(default=100, metadata=settings.POSITIVE)
    arm0_mean: float = 0.0
    arm1_mean: float = 0.1
    reward_std: float = field(default=0.5, metadata=settings.STRICT)
    pulls_per_episode: int = field(default=20, metadata=settings.POSITIVE)
    init: str = field(default="chained", metadata={"choices": ("chained", "prior")})
    prior: priors.PriorSettings = field(default_factory=lambda: priors.PriorSettings(std1=0.5, std2=1.0))

    @property
    def capacity(self) -> int:
        return self.episodes * self.pulls_per_episode


class Carry(NamedTuple):
    key: jax.Array
    theta: jax.Array  # [NUM_ARMS], the last posterior sample (chained initialisation)
    data: buffer.Buffer  # rows {"arm": int32, "reward": f32}
    episode: jax.Array  # int32, episodes done


def init(key: jax.Array, cfg: Config) -> Carry:
    key, k_theta = jax.random.split(key)
    theta = priors.sample_prior(k_theta, cfg.prior.record(), jnp.zeros((NUM_ARMS,), jnp.float32))
    row = {"arm": jnp.zeros((), jnp.int32), "reward": jnp.zeros((), jnp.float32)}
    return Carry(key, theta, buffer.init(row, cfg.capacity), jnp.zeros((), jnp.int32))


def log_likelihood(cfg: Config):
    def ll(theta, x):
        # theta[arm] with a dense gradient (indexing's scatter-add is slow vmapped on a GPU)
        mean = theta @ jax.nn.one_hot(x["arm"], NUM_ARMS, dtype=theta.dtype)
        return priors.normal_log_density(x["reward"], mean, cfg.likelihood_std)

    return ll


def exact_posterior(data: buffer.Buffer, cfg: Config) -> gaussian.Normal:
    """The conjugate posterior of both arm means given ``data`` (Gaussian prior)."""
    count, total = gaussian.grouped_stats(
        data.data["reward"], data.data["arm"], buffer.valid_mask(data), NUM_ARMS
    )
    return gaussian.posterior(cfg.prior.mean, cfg.prior.std, cfg.likelihood_std, count, total)


def posterior_sample(key: jax.Array, carry: Carry, cfg: Config) -> tuple[jax.Array, dict]:
    """PLAN: one sample of both arm means, exact (PSRL) or by SARAH-LD (LaPSRL)."""

    def exact(key, data):
        return gaussian.sample(key, exact_posterior(data, cfg))

    return posterior_sampling.sample(
        key, cfg, carry.theta, carry.data, carry.episode + 1, log_likelihood=log_likelihood(cfg), exact=exact
    )


def episode(carry: Carry, cfg: Config) -> tuple[Carry, dict]:
    key, k_plan, k_pull = jax.random.split(carry.key, 3)
    means = jnp.asarray([cfg.arm0_mean, cfg.arm1_mean], jnp.float32)
    # PLAN
    theta, info = posterior_sample(k_plan, carry, cfg)
    arm = jnp.argmax(theta).astype(jnp.int32)
    # ACT: the chosen arm, pulls_per_episode times
    rewards = means[arm] + cfg.reward_std * jax.random.normal(k_pull, (cfg.pulls_per_episode,))
    # UPDATE POSTERIOR DATA
    rows = {"arm": jnp.full((cfg.pulls_per_episode,), arm), "reward": rewards}
    data = buffer.add(carry.data, rows)
    regret = cfg.pulls_per_episode * (jnp.max(means) - means[arm])
    metrics = {"regret": regret, "arm": arm, "theta": theta, **info}
    # sampler accuracy: distance of the played sample from the exact posterior
    if cfg.prior.kind == "gaussian":
        # the barrier: the same fusion in one- and many-device programs (a sharded run equals one-device)
        post = jax.lax.optimization_barrier(exact_posterior(carry.data, cfg))
        metrics["posterior_z2"] = gaussian.mahalanobis2(theta, post)
    return Carry(key, theta, data, carry.episode + 1), metrics


def panels(metrics: dict[str, np.ndarray], cfg: Config) -> list[Panel]:
    pulls = (np.arange(metrics["regret"].shape[1]) + 1) * cfg.pulls_per_episode
    regret, cost = np.cumsum(metrics["regret"], 1), metrics["grad_evals"].astype(np.float64)
    return [
        Panel("Expected regret", "cumulative expected regret", "pulls", regret, pulls),
        Panel("Sampler cost", "per-datum gradient evaluations", "pulls", cost, pulls),
    ]


def summary(metrics: dict[str, np.ndarray], cfg: Config) -> dict[str, float]:
    cum = metrics["regret"].sum(1)
    return {
        "final cumulative regret": float(cum.mean()),
        "s.e.": summary_se(cum),
        "optimal-arm share": float((metrics["regret"] == 0).mean()),
        "grad evals / episode": float(metrics["grad_evals"].mean()),
        "cap bound (share)": float(metrics["capped"].mean()),
    }


EXPERIMENT = Experiment("bandit", Config, init, episode, panels, summary)

# Config overrides for tests/test_contract.py: seconds on a CPU.
TINY = {"episodes": 2, "agent": "lapsrl", "prior": "mixture", "pulls_per_episode": 4, "max_steps": 50}
