"""Experiment 3: LaPSRL on Reacher-v5 with an MLP dynamics model (paper Fig. 1c; appendix, Reacher).

Per seed and episode:

1. RESET MJX Reacher-v5 from ``reacher_common.reset_key(seed_key, episode)``: the same initial state
   the oracle sweep (``reacher_oracle``) meets in that seed and episode.
2. SAMPLE a model: chained SARAH-LD (``samplers/sarah_ld.py``) on the Gaussian transition likelihood
   of every transition so far (``models/dynamics.py``: a ``layers x hidden`` MLP from
   ``[cos q, sin q, qvel/10, action]`` to the normalised change of ``(q, qvel)``; likelihood std 0.5;
   elementwise Gaussian prior), started from the previous episode's sample, ``fixed_steps`` steps with
   Algorithm 3's step size (``alpha = alpha_per_n * n``, ``L = alpha / n``; or ``step_size`` if set).
   In the first episode (``n = 0``) the sample is the prior draw made in :func:`init` (no Langevin
   steps). A sample with a non-finite entry is not used: the planner acts on, and the next chain
   starts from, the previous sample, and ``nonfinite`` flags the episode.
3. PLAN AND ACT: every step, iCEM (``planners/icem.py``, the settings of ``reacher_common.
   ICEMSettings``, shared with the oracle) plans in the sampled model with Reacher-v5's own reward
   computed from the modelled joint angles (forward kinematics); the first action is executed in MJX.
4. UPDATE: the episode's transitions join the buffer (capacity ``episodes * episode_length``: it holds
   them all).

Regret against the oracle on the same initial state: the oracle's return is the ``return`` of the
``reacher_oracle`` sweep with the same base seed and seed count (the reset key is shared, and
``init_qpos``/``init_qvel`` are recorded here and there to check it);
``reacher_oracle.regret_vs_oracle`` pairs the two result files. The oracle's mean return over the
initial-state distribution, ``oracle_mean_return``, is the reference every agent of the figure shares.

Metrics per episode: ``return``, ``rewards [T]``, ``final_distance``, ``planned_return``,
``init_qpos [4]``, ``init_qvel [4]``, ``num_data`` (transitions the sample was conditioned on),
``train_nll`` (mean NLL of the sample on those), ``model_error`` (one-step fingertip error of the sample
on this episode's transitions, m), ``nonfinite``, ``grad_evals``, ``langevin_steps``, ``step_size``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from lapsrl_mjx import settings
from lapsrl_mjx.agents.lapsrl import langevin_sample
from lapsrl_mjx.data import buffer
from lapsrl_mjx.experiments import reacher_common, reacher_report
from lapsrl_mjx.experiments.base import Experiment
from lapsrl_mjx.experiments.reacher_common import ICEMSettings
from lapsrl_mjx.models import dynamics, mlp, mlp_grad, priors
from lapsrl_mjx.planners import icem
from lapsrl_mjx.samplers.sampler_settings import SamplerSettings
from lapsrl_mjx.samplers.schedule import Schedule


@dataclasses.dataclass(frozen=True)
class Config:
    """One LaPSRL Reacher variant: its leaves and five parts (prior, schedule, sampler, model, planner).

    Standard deviations throughout: the paper's prior N(0, 0.1) is read as N(mean, variance), as for
    the bandit and Cartpole, so ``prior.std = sqrt(0.1)``. The schedule's defaults are the paper's
    (alpha = 10000 n, 150,000 steps every sampling); the sampler's cap is the same.

    Attributes:
        episodes: episodes per seed (the runner fills it from the sweep file).
        episode_length: MJX steps per episode (Reacher-v5's limit: 50).
        likelihood_std: the transition likelihood's noise (traced: variants that differ in it group).
        oracle_mean_return: the regret's reference (:data:`reacher_common.ORACLE_MEAN_RETURN`).
    """

    episodes: int = field(default=100, metadata={"range": (1, None)})
    episode_length: int = field(default=reacher_common.EPISODE_LENGTH, metadata={"range": (1, 1000)})
    likelihood_std: float = field(default=0.5, metadata=settings.TRACED)
    prior: priors.PriorSettings = field(default_factory=lambda: priors.PriorSettings(std=math.sqrt(0.1)))
    schedule: Schedule = field(default_factory=lambda: Schedule(alpha_per_n=1e4, fixed_steps=150_000))
    sampler: SamplerSettings = field(default_factory=lambda: SamplerSettings(max_steps=150_000))
    model: dynamics.ModelSettings = field(default_factory=dynamics.ModelSettings)
    planner: ICEMSettings = field(default_factory=ICEMSettings)
    oracle_mean_return: float = reacher_common.ORACLE_MEAN_RETURN

    def __post_init__(self):
        settings.check(self)

    def validate(self) -> str | None:
        kernel = self.sampler.kernel
        if kernel != "xla" and self.model.activation not in mlp_grad.DERIVATIVES:
            return f"sampler.kernel {kernel!r} needs model.activation in {tuple(mlp_grad.DERIVATIVES)}"
        return None

    @property
    def capacity(self) -> int:
        return self.episodes * self.episode_length


class Carry(NamedTuple):
    seed_key: jax.Array  # the runner's key of this seed (the reset stream is derived from it)
    key: jax.Array  # sampler and planner stream
    theta: mlp.Params  # the last finite sample (the chain's start)
    data: buffer.Buffer  # rows {"x": [8], "y": [4 or 6]}
    episode: jax.Array  # int32, episodes done


def init(key: jax.Array, cfg: Config) -> Carry:
    k_carry = reacher_common.carried_key(key)
    k_carry, k_theta = jax.random.split(k_carry)
    theta = priors.sample_prior(k_theta, cfg.prior.record(), dynamics.init_like(cfg.model.sizes))
    row = {"x": jnp.zeros((dynamics.IN_DIM,), jnp.float32), "y": jnp.zeros((dynamics.OUT_DIM,), jnp.float32)}
    return Carry(key, k_carry, theta, buffer.init(row, cfg.capacity), jnp.zeros((), jnp.int32))


def log_likelihood(cfg: Config):
    def ll(theta, row):
        return dynamics.log_likelihood(
            theta, row, cfg.likelihood_std, cfg.model.activation, cfg.model.precision
        )

    return ll


def posterior_sample(key: jax.Array, carry: Carry, cfg: Config) -> tuple[mlp.Params, dict]:
    """Chained SARAH-LD from ``carry.theta`` through the shared LaPSRL step (``agents.lapsrl``).

    With an empty buffer (episode 1) the sample is a prior draw and no Langevin step is taken. A
    non-finite sample is replaced by ``carry.theta`` and flagged (``nonfinite``).
    """
    return langevin_sample(
        key,
        carry.theta,
        carry.data,
        carry.episode + 1,
        cfg,
        log_likelihood(cfg),
        prior_when_empty=True,
        kernel_options=kernel_options(cfg),
    )


def kernel_options(cfg: Config) -> dict:
    """``sarah_ld.sample``'s options for ``cfg.sampler.kernel`` (``"auto"`` resolved for the backend that
    traces): none for ``"xla"``; for ``"manual_difference"`` the hand-written gradient of
    ``models/mlp_grad.py`` (this model and likelihood) and its minibatch difference in one pass."""
    if cfg.sampler.kernel_on() == "xla":
        return {}
    sizes = (dynamics.IN_DIM, *cfg.model.sizes, dynamics.OUT_DIM)
    m, std = cfg.model, cfg.likelihood_std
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


def _arm(state) -> dynamics.ArmState:
    return dynamics.ArmState(state.qpos[:2], state.qvel[:2], state.qpos[2:])


def act(key: jax.Array, theta: mlp.Params, state0, cfg: Config):
    """iCEM in the sampled model, ``episode_length`` steps executed in MJX.

    Returns:
        ``(rows, rewards [T], planned returns [T], final env state)``; ``rows`` has leading axis T.
    """
    env = reacher_common.environment()
    params = env.default_params()
    planner_cfg = cfg.planner.config()

    def model(s, a):
        return dynamics.step(theta, s, a, cfg.model.activation, cfg.model.precision)

    def body(carry, k):
        state, planner = carry
        action, planner, info = icem.plan(k, planner, _arm(state), model, dynamics.reward, planner_cfg)
        out = env.step(state, action, params)
        row = dynamics.rows_from_transitions(
            state.qpos[:2], state.qvel[:2], action, out.state.qpos[:2], out.state.qvel[:2]
        )
        return (out.state, planner), (row, out.reward, info["planned_return"])

    keys = jax.random.split(key, cfg.episode_length)
    (final, _), (rows, rewards, planned) = jax.lax.scan(body, (state0, icem.init(planner_cfg)), keys)
    return rows, rewards, planned, final


def one_step_error(theta: mlp.Params, rows: dict, cfg: Config) -> jax.Array:
    """Mean one-step fingertip error (m) of the model on transitions ``rows`` (leading axis T)."""
    sc = dynamics.SCALES
    x = rows["x"]
    qvel = x[:, 4:6] * sc.vel
    q = jnp.arctan2(x[:, 2:4], x[:, 0:2])
    q_model, _ = dynamics.predict(theta, q, qvel, x[:, 6:8], cfg.model.activation, cfg.model.precision)
    q_true = q + sc.dq * rows["y"][:, :2]
    err = dynamics.fingertip(q_model) - dynamics.fingertip(q_true)
    return jnp.mean(jnp.linalg.norm(err, axis=-1))


def episode(carry: Carry, cfg: Config) -> tuple[Carry, dict]:
    env = reacher_common.environment()
    # four keys, the last unused (an in-episode oracle's, once): the streams the record's runs drew
    key, k_sample, k_act, _ = jax.random.split(carry.key, 4)
    state0, _ = env.reset(reacher_common.reset_key(carry.seed_key, carry.episode), env.default_params())
    # SAMPLE (chained); a non-finite sample is replaced by the previous one
    theta, info = posterior_sample(k_sample, carry, cfg)

    def nll(th):
        d, m = carry.data, cfg.model
        return dynamics.mean_nll(th, d.data, d.count, cfg.likelihood_std, m.activation, m.precision)

    theta, finite = keep_finite(theta, carry.theta, nll(theta))
    train_nll = nll(theta)  # 0 on the empty buffer of episode 1
    # PLAN in the sampled model with the true reward, ACT in MJX
    rows, rewards, planned, final = act(k_act, theta, state0, cfg)
    # UPDATE the data
    data = buffer.add(carry.data, rows)
    metrics = {
        "return": rewards.sum(),
        "rewards": rewards,
        "final_distance": jnp.linalg.norm(final.tip_minus_target),
        "planned_return": planned.mean(),
        "init_qpos": state0.qpos,
        "init_qvel": state0.qvel,
        "num_data": carry.data.count,
        "train_nll": train_nll,
        "model_error": one_step_error(theta, rows, cfg),
        **info,
        "nonfinite": info["nonfinite"] | ~finite,
    }
    return Carry(carry.seed_key, key, theta, data, carry.episode + 1), metrics


EXPERIMENT = Experiment(
    "reacher",
    Config,
    init,
    episode,
    reacher_report.panels,
    reacher_report.summary,
    environment=reacher_common.environment_record,
)

# The contract test's smallest run (tests/test_contract.py), also tests/test_reacher_experiment.py's (the
# same programs, so the session's compilation cache serves both): 5-step episodes, a 2x8 network, a
# tiny planner, 40 SARAH-LD steps of a fixed size.
TINY = {
    "episodes": 3,
    "episode_length": 5,
    "horizon": 3,
    "iterations": 2,
    "population": 8,
    "elites": 2,
    "hidden": 8,
    "fixed_steps": 40,
    "max_steps": 40,
    "step_size": 1e-3,
}
