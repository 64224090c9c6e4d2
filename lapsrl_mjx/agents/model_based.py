"""Model-based LaPSRL with a neural dynamics model (the paper's Reacher agent, for any environment).

Per episode (paper Algorithm 2 with a planner for the policy):

1. SAMPLE a model: chained SARAH-LD (``samplers/sarah_ld.py``, through ``agents.lapsrl.langevin_sample``)
   on the Gaussian likelihood of every transition so far (``models/dynamics.py``: an MLP from the
   environment's features to its targets), started from the previous episode's sample, with the schedule's
   step size and number of steps (Algorithm 3). In the first episode (no data) the sample is the prior draw
   made in :func:`init`. A sample with a non-finite entry (or training NLL) is not used: the agent acts on,
   and the next chain starts from, the previous sample, and ``nonfinite`` flags the episode.
2. PLAN AND ACT: every step, iCEM (``planners/icem.py``) plans in the sampled model with the environment's
   known reward, within its action box; the first action is executed in the real environment.
3. UPDATE: the episode's transitions join the buffer (capacity ``episodes * episode_length``: all of them).

An environment gives a ``models/dynamics.ModelSpec``; an experiment subclasses :class:`Config` and calls
:func:`init` and :func:`episode` (``experiments/reacher.py``, ``experiments/pendulum.py``).

Metrics per episode: ``return``, ``rewards [T]``, ``planned_return``, ``num_data``, ``train_nll`` (the
sample's mean NLL on its data; 0 in the first episode), ``model_error`` (the spec's one-step error on this
episode's transitions) and the sampler's (``agents.lapsrl.exact_info``'s keys).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from lapsrl_mjx import settings
from lapsrl_mjx.agents.lapsrl import langevin_sample
from lapsrl_mjx.data import buffer
from lapsrl_mjx.models import dynamics, mlp, mlp_grad, priors
from lapsrl_mjx.models.dynamics import ModelSpec
from lapsrl_mjx.planners import icem
from lapsrl_mjx.samplers.sampler_settings import SamplerSettings
from lapsrl_mjx.samplers.schedule import Schedule


@dataclasses.dataclass(frozen=True)
class Config:
    """The agent's settings: its leaves and five parts (prior, schedule, sampler, model, planner).
    An experiment subclasses it, to add its own leaves and give its own defaults.

    Attributes:
        episodes: episodes per seed (the runner fills it from the sweep file).
        episode_length: environment steps per episode.
        likelihood_std: the transition likelihood's noise (traced: variants that differ in it group).
    """

    episodes: int = field(default=100, metadata={"range": (1, None)})
    episode_length: int = field(default=50, metadata={"range": (1, 1000)})
    likelihood_std: float = field(default=0.5, metadata=settings.TRACED)
    prior: priors.PriorSettings = field(default_factory=lambda: priors.PriorSettings(std=math.sqrt(0.1)))
    schedule: Schedule = field(default_factory=lambda: Schedule(alpha_per_n=1e4, fixed_steps=150_000))
    sampler: SamplerSettings = field(default_factory=lambda: SamplerSettings(max_steps=150_000))
    model: dynamics.ModelSettings = field(default_factory=dynamics.ModelSettings)
    planner: icem.ICEMSettings = field(default_factory=icem.ICEMSettings)

    def __post_init__(self):
        settings.check(self)

    def validate(self) -> str | None:
        if self.sampler.kernel != "xla" and self.model.activation not in mlp_grad.DERIVATIVES:
            kernel = self.sampler.kernel
            return f"sampler.kernel {kernel!r} needs model.activation in {tuple(mlp_grad.DERIVATIVES)}"
        return None

    @property
    def capacity(self) -> int:
        return self.episodes * self.episode_length


class Carry(NamedTuple):
    seed_key: jax.Array  # the runner's key of this seed (an experiment derives its reset stream from it)
    key: jax.Array  # the sampler's and planner's stream
    theta: mlp.Params  # the last finite sample (the chain's start)
    data: buffer.Buffer  # rows {"x": [in_dim], "y": [out_dim]}
    episode: jax.Array  # int32, episodes done


def init(seed_key: jax.Array, key: jax.Array, cfg: Config, spec: ModelSpec) -> Carry:
    """The carry before the first episode: a prior draw of the network and an empty buffer.

    Args:
        seed_key: the runner's key of the seed (kept for the experiment's reset stream).
        key: the agent's own stream (independent of the resets).
    """
    key, k_theta = jax.random.split(key)
    template = dynamics.init_like(spec.sizes(cfg.model))
    theta = priors.sample_prior(k_theta, cfg.prior.record(), template)
    row = {"x": jnp.zeros((spec.in_dim,), jnp.float32), "y": jnp.zeros((spec.out_dim,), jnp.float32)}
    return Carry(seed_key, key, theta, buffer.init(row, cfg.capacity), jnp.zeros((), jnp.int32))


def log_likelihood(cfg: Config) -> Callable[[mlp.Params, dict], jax.Array]:
    """The per-datum log-likelihood ``ll(theta, row)`` that SARAH-LD samples with."""

    def ll(theta, row):
        return dynamics.log_likelihood(
            theta, row, cfg.likelihood_std, cfg.model.activation, cfg.model.precision
        )

    return ll


def kernel_options(cfg: Config, spec: ModelSpec) -> dict:
    """``sarah_ld.sample``'s options for ``cfg.sampler.kernel`` (``"auto"`` resolved for the backend that
    traces): none for XLA's gradients, else the hand-written gradient of ``models/mlp_grad.py`` and its
    minibatch difference in one pass (``"manual_difference"``)."""
    if cfg.sampler.kernel_on() == "xla":
        return {}
    sizes, std, m = spec.sizes(cfg.model), cfg.likelihood_std, cfg.model
    return {
        "loglik_grad": mlp_grad.loglik_grad_fn(sizes, std, m.activation, m.precision),
        "loglik_grad_difference": mlp_grad.loglik_grad_fn(
            sizes, std, m.activation, m.precision, signs=(1.0, -1.0)
        ),
    }


def keep_finite(
    new: mlp.Params, old: mlp.Params, score: jax.Array | None = None
) -> tuple[mlp.Params, jax.Array]:
    """``(new, True)`` if every entry of ``new`` (and ``score``, e.g. its training NLL) is finite, else
    ``(old, False)``: huge but finite weights overflow the NLL and are caught by ``score``."""
    finite = jnp.all(jnp.isfinite(ravel_pytree(new)[0]))
    if score is not None:
        finite = finite & jnp.isfinite(score)
    return jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, old), finite


def posterior_sample(key: jax.Array, carry: Carry, cfg: Config, spec: ModelSpec):
    """SAMPLE: chained SARAH-LD from ``carry.theta``; ``(theta, info, train_nll)``."""
    theta, info = langevin_sample(
        key,
        carry.theta,
        carry.data,
        carry.episode + 1,
        cfg,
        log_likelihood(cfg),
        prior_when_empty=True,
        kernel_options=kernel_options(cfg, spec),
    )

    def nll(th):
        d, m = carry.data, cfg.model
        return dynamics.mean_nll(th, d.data, d.count, cfg.likelihood_std, m.activation, m.precision)

    theta, finite = keep_finite(theta, carry.theta, nll(theta))
    return theta, {**info, "nonfinite": info["nonfinite"] | ~finite}, nll(theta)


def model_step(theta: mlp.Params, cfg: Config, spec: ModelSpec) -> Callable[[Any, jax.Array], Any]:
    """The sampled model as the planner's dynamics ``s, a -> s_next``."""

    def step(s, a):
        y = mlp.apply(theta, spec.features(s, a), cfg.model.activation, precision=cfg.model.precision)
        return spec.next_state(s, a, y)

    return step


def act(key: jax.Array, theta: mlp.Params, env: Any, env_state0: Any, cfg: Config, spec: ModelSpec):
    """PLAN AND ACT: iCEM in the sampled model, ``episode_length`` steps executed in ``env``.

    Returns:
        ``(rows, rewards [T], planned returns [T], model error [], final env state)``; ``rows`` has
        leading axis T.
    """
    params = env.default_params()
    planner_cfg = cfg.planner.config(spec.action_low, spec.action_high)
    model = model_step(theta, cfg, spec)

    def body(carry, k):
        state, planner = carry
        s = spec.observe(state)
        action, planner, info = icem.plan(k, planner, s, model, spec.reward, planner_cfg)
        out = env.step(state, action, params)
        s_next = spec.observe(out.state)
        row = {"x": spec.features(s, action), "y": spec.targets(s, action, s_next)}
        return (out.state, planner), (row, out.reward, info["planned_return"], (s, action, s_next))

    keys = jax.random.split(key, cfg.episode_length)
    carry0 = (env_state0, icem.init(planner_cfg))
    (final, _), (rows, rewards, planned, (s, a, s_next)) = jax.lax.scan(body, carry0, keys)
    error = jnp.mean(jax.vmap(lambda s, a, t: spec.error(model(s, a), t))(s, a, s_next))
    return rows, rewards, planned, error, final


def episode(carry: Carry, cfg: Config, spec: ModelSpec, env: Any, env_state0: Any):
    """One episode from ``env_state0``: SAMPLE, PLAN AND ACT, UPDATE.

    Returns:
        ``(carry, metrics, final env state, key)``: ``key`` is a fresh key of this episode's that the
        agent did not use (for an experiment's own draws, e.g. an oracle run in the episode).
    """
    key, k_sample, k_act, k_extra = jax.random.split(carry.key, 4)
    theta, info, train_nll = posterior_sample(k_sample, carry, cfg, spec)
    rows, rewards, planned, error, final = act(k_act, theta, env, env_state0, cfg, spec)
    metrics = {
        "return": rewards.sum(),
        "rewards": rewards,
        "planned_return": planned.mean(),
        "num_data": carry.data.count,
        "train_nll": train_nll,
        "model_error": error,
        **info,
    }
    data = buffer.add(carry.data, rows)
    return Carry(carry.seed_key, key, theta, data, carry.episode + 1), metrics, final, k_extra


# The smallest run of a model-based experiment (its TINY, tests/test_contract.py's): 3 episodes, a 2x8
# network, a tiny planner, 40 SARAH-LD steps of a fixed size; each experiment adds its episode length.
TINY = {
    "episodes": 3,
    "horizon": 3,
    "iterations": 2,
    "population": 8,
    "elites": 2,
    "hidden": 8,
    "fixed_steps": 40,
    "max_steps": 40,
    "step_size": 1e-3,
}
