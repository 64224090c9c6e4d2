"""Experiment 2: Cartpole with an LQR model (paper Sec. "Continuous MDPs", Fig. 1b; appendix details).

Each episode the agent samples a linear model ``s' = A s + B a`` (``theta = {"A": [4, 4], "B": [4, 1]}``)
from its posterior given every transition so far (``agent``: ``psrl``, the conjugate BLR posterior,
``posteriors/blr.py``; ``lapsrl``, SARAH-LD on ``models/lqr.py``'s likelihood with the Algorithm 3
schedule), solves the DARE for it and plays ``a = clip(-K s, -1, 1)`` on ``envs/cartpole.py`` for at most
``horizon`` steps (a fixed-shape scan with an "alive" mask; only alive transitions enter the buffer). Where
the Riccati solve fails the policy is the zero action (``fallback``, ``planners/riccati.py``).

Metrics per episode: ``length``, ``solved`` (``horizon`` steps without termination), ``fallback``,
``num_data`` and the sampler's (``grad_evals``, ``langevin_steps``, ``requested_steps``, ``capped``,
``step_size``, ``nonfinite``); with the zero-mean Gaussian prior ``posterior_z2``, the squared Mahalanobis
distance of the sample from the exact posterior (chi^2_20 for exact draws). Fig. 1b is the fraction of
runs that have solved the task by each episode.
"""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx.agents import lapsrl, posterior_sampling
from lapsrl_mjx.agents.lapsrl import LaPSRLConfig
from lapsrl_mjx.data import buffer
from lapsrl_mjx.envs.cartpole import Cartpole, CartpoleParams
from lapsrl_mjx.experiments.base import Experiment, Panel
from lapsrl_mjx.models import lqr, priors
from lapsrl_mjx.planners import riccati
from lapsrl_mjx.posteriors import blr
from lapsrl_mjx.samplers.schedule import Schedule
from lapsrl_mjx.settings import POSITIVE, STRICT
from lapsrl_mjx.stats import summary_se


@dataclasses.dataclass(frozen=True)
class Config(LaPSRLConfig):
    """One variant of the Cartpole experiment (agent, prior, schedule, sampler: ``LaPSRLConfig``); standard
    deviations throughout. The paper's 0.5 N(0, 1) + 0.5 N(1, 0.25) has stds 1 and 0.5 (the defaults)."""

    PSRL_ZERO_MEAN: ClassVar[bool] = True  # the BLR posterior has a zero prior mean

    episodes: int = field(default=30, metadata=POSITIVE)
    horizon: int = field(default=200, metadata=POSITIVE)
    # LQR stage cost s'Qs + r a^2 (Q diagonal)
    q_x: float = field(default=1.0, metadata=STRICT)
    q_x_dot: float = field(default=1.0, metadata=STRICT)
    q_theta: float = field(default=10.0, metadata=STRICT)
    q_theta_dot: float = field(default=1.0, metadata=STRICT)
    r: float = field(default=1.0, metadata=STRICT)
    init: str = field(default="standard_normal", metadata={"choices": lapsrl.INITS})
    schedule: Schedule = field(default_factory=lambda: Schedule(alpha_per_n=100.0))

    @property
    def capacity(self) -> int:
        return self.episodes * self.horizon

    def cost(self) -> tuple[jax.Array, jax.Array]:
        Q = jnp.diag(jnp.asarray([self.q_x, self.q_x_dot, self.q_theta, self.q_theta_dot], jnp.float32))
        return Q, jnp.full((1, 1), self.r, jnp.float32)


class Carry(NamedTuple):
    key: jax.Array
    theta: dict  # the last sample {"A": [4, 4], "B": [4, 1]} (for chained initialisation)
    data: buffer.Buffer  # rows {"s": [4], "a": [1], "s_next": [4]}
    episode: jax.Array  # int32, episodes done


def init(key: jax.Array, cfg: Config) -> Carry:
    key, k_theta = jax.random.split(key)
    theta = priors.sample_prior(k_theta, cfg.prior.record(), lqr.init_theta())
    row = {"s": jnp.zeros((4,), jnp.float32), "a": jnp.zeros((1,), jnp.float32), "s_next": jnp.zeros((4,))}
    return Carry(key, theta, buffer.init(row, cfg.capacity), jnp.zeros((), jnp.int32))


def exact_posterior(data: buffer.Buffer, cfg: Config) -> blr.BLRPosterior:
    """The conjugate Bayesian-linear-regression posterior of ``W = [A B]`` given ``data`` (zero-mean
    Gaussian prior)."""
    X, Y = lqr.to_regression(data.data)
    return blr.posterior(X, Y, data.count, cfg.likelihood_std, cfg.prior.std)


def posterior_z2(theta: dict, post: blr.BLRPosterior) -> jax.Array:
    """Squared Mahalanobis distance of the model ``theta = {"A", "B"}`` from ``post`` (chi^2_20 for an
    exact draw)."""
    return blr.mahalanobis2(jnp.concatenate([theta["A"], theta["B"]], axis=1), post)


def posterior_sample(key: jax.Array, carry: Carry, cfg: Config) -> tuple[dict, dict]:
    """PLAN (1/2): one model sample, exact (PSRL, BLR) or by SARAH-LD (LaPSRL)."""

    def exact(key, data):
        return blr.split(blr.sample(key, exact_posterior(data, cfg)), lqr.STATE_DIM)

    return posterior_sampling.sample(
        key,
        cfg,
        carry.theta,
        carry.data,
        carry.episode + 1,
        log_likelihood=lambda th, x: lqr.log_likelihood(th, x, cfg.likelihood_std),
        exact=exact,
    )


def plan(theta: dict, cfg: Config) -> tuple[jax.Array, jax.Array]:
    """PLAN (2/2): the LQR gain ``K`` ``[1, 4]`` of the sampled model and whether the DARE solve
    succeeded; on failure ``K = 0`` (the zero-action fallback, counted as ``fallback``)."""
    Q, R = cfg.cost()
    _, K, ok = riccati.solve_dare(theta["A"], theta["B"], Q, R)
    return K, ok


def rollout(key: jax.Array, K: jax.Array, cfg: Config):
    """ACT: ``a = clip(-K s, -1, 1)`` for ``horizon`` steps. Returns ``(rows, alive, terminated)``: the
    transitions ``{"s", "a", "s_next"}`` ``[horizon, ...]``, the bool ``[horizon]`` mask of the steps taken
    before termination, and whether the episode terminated (not the time limit)."""
    env = Cartpole(max_steps=cfg.horizon)
    params = CartpoleParams()
    state, _ = env.reset(key, params)

    def body(c, _):
        state, alive = c
        s = state.vector
        a = jnp.clip(riccati.lqr_action(K, s), -1.0, 1.0)
        out = env.step(state, a, params)
        # freeze the state once terminated, so nothing unbounded is computed after the end
        next_state = jax.tree.map(lambda n, o: jnp.where(alive, n, o), out.state, state)
        row = {"s": s, "a": a, "s_next": out.state.vector}
        return (next_state, alive & ~out.terminated), (row, alive, alive & out.terminated)

    _, (rows, alive, term) = jax.lax.scan(body, (state, jnp.ones((), bool)), None, length=cfg.horizon)
    return rows, alive, jnp.any(term)


def episode(carry: Carry, cfg: Config) -> tuple[Carry, dict]:
    key, k_plan, k_env = jax.random.split(carry.key, 3)
    # PLAN: sample a model, then the LQR gain for it (zero gain = zero action if the solve fails)
    theta, info = posterior_sample(k_plan, carry, cfg)
    K, ok = plan(theta, cfg)
    # ACT
    rows, alive, terminated = rollout(k_env, K, cfg)
    # UPDATE POSTERIOR DATA: alive transitions only
    data = buffer.add(carry.data, rows, mask=alive)
    length = jnp.sum(alive.astype(jnp.int32))
    metrics = {
        "length": length,
        "solved": (length == cfg.horizon) & ~terminated,
        "fallback": ~ok,
        "num_data": carry.data.count,
        **info,
    }
    if cfg.prior.kind == "gaussian" and cfg.prior.mean == 0.0:  # sampler accuracy against the exact posterior
        post = jax.lax.optimization_barrier(exact_posterior(carry.data, cfg))  # as in the bandit
        metrics["posterior_z2"] = posterior_z2(theta, post)
    return Carry(key, theta, data, carry.episode + 1), metrics


def _first_solve(solved: np.ndarray) -> np.ndarray:
    """1-based episode of the first solve per seed; ``nan`` if never solved."""
    hit = solved.any(1)
    return np.where(hit, solved.argmax(1) + 1.0, np.nan)


def panels(metrics: dict[str, np.ndarray], cfg: Config) -> list[Panel]:
    """Fig. 1b first (the fraction of runs that *have* solved by each episode), then the success rate."""
    ep = np.arange(metrics["solved"].shape[1]) + 1
    solved, length = metrics["solved"].astype(np.float64), metrics["length"].astype(np.float64)
    have_solved, cost = np.maximum.accumulate(solved, 1), metrics["grad_evals"].astype(np.float64)
    return [
        Panel("Cartpole (Fig. 1b)", "fraction of runs that have solved", "episode", have_solved, ep),
        Panel("Solved in this episode", "fraction of runs", "episode", solved, ep),
        Panel("Episode length", "steps before failure", "episode", length, ep),
        Panel("Sampler cost", "per-datum gradient evaluations", "episode", cost, ep),
    ]


def summary(metrics: dict[str, np.ndarray], cfg: Config) -> dict[str, float]:
    solved = metrics["solved"].astype(bool)
    last = solved[:, -1].astype(np.float64)
    first = _first_solve(solved)
    hit = first[~np.isnan(first)]
    return {
        "solved at last episode": float(last.mean()),
        "s.e.": summary_se(last),
        "ever solved (share)": float((~np.isnan(first)).mean()),
        "episodes to first solve (median)": float(np.median(hit)) if hit.size else float("nan"),
        "episodes to first solve (q25)": float(np.percentile(hit, 25)) if hit.size else float("nan"),
        "episodes to first solve (q75)": float(np.percentile(hit, 75)) if hit.size else float("nan"),
        "fallback (share)": float(metrics["fallback"].mean()),
        "grad evals / episode": float(metrics["grad_evals"].mean()),
        "cap bound (share)": float(metrics["capped"].mean()),
    }


EXPERIMENT = Experiment("cartpole", Config, init, episode, panels, summary)

# Config overrides for tests/test_contract.py: seconds on a CPU.
TINY = {"episodes": 2, "agent": "lapsrl", "prior": "mixture", "horizon": 8, "max_steps": 50}
