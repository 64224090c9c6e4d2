"""Experiment 3: LaPSRL on Reacher-v5 with an MLP dynamics model (paper Fig. 1c; appendix, Reacher).

The agent is ``agents/model_based.py`` (chained SARAH-LD on an MLP transition model, iCEM in the sampled
model with the known reward); this module gives it the Reacher: the arm's model spec
(``envs/reacher_model.py``: features ``[cos q, sin q, qvel/10, action]``, the normalised change of
``(q, qvel)`` as target, Reacher-v5's reward by forward kinematics, the fingertip error), the MJX env and
the paper's defaults (likelihood std 0.5, prior N(0, 0.1), alpha = 10000 n, 150,000 steps a sample).

Each episode resets MJX Reacher-v5 from ``keys.reset_key(seed_key, episode)``: the same initial state
the oracle sweep (``reacher_oracle``) meets in that seed and episode. Regret against the oracle on the
same initial state: ``reacher_oracle.regret_vs_oracle`` pairs the two result files (``init_qpos`` /
``init_qvel`` are recorded here and there to check it). The oracle's mean return over the initial-state
distribution, ``oracle_mean_return``, is the reference every agent of the figure shares.

Metrics per episode: the agent's (``agents/model_based.py``; ``model_error`` is the one-step fingertip
error, m), ``final_distance``, ``init_qpos [4]``, ``init_qvel [4]``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import field

import jax
import jax.numpy as jnp

from lapsrl_mjx.agents import model_based
from lapsrl_mjx.envs import reacher_model
from lapsrl_mjx.experiments import keys, model_based_report, reacher_common
from lapsrl_mjx.experiments.base import Experiment


@dataclasses.dataclass(frozen=True)
class Config(model_based.Config):
    """One LaPSRL Reacher variant: the agent's settings (``model_based.Config``) with the paper's defaults.

    Standard deviations throughout: the paper's prior N(0, 0.1) is read as N(mean, variance), as for
    the bandit and Cartpole, so ``prior.std = sqrt(0.1)``. The schedule's defaults are the paper's
    (alpha = 10000 n, 150,000 steps every sampling); the sampler's cap is the same.

    Attributes:
        oracle_mean_return: the regret's reference (:data:`reacher_common.ORACLE_MEAN_RETURN`).
    """

    episode_length: int = field(default=reacher_common.EPISODE_LENGTH, metadata={"range": (1, 1000)})
    oracle_mean_return: float = reacher_common.ORACLE_MEAN_RETURN


def spec(cfg: Config) -> model_based.ModelSpec:
    """The arm's model spec, within the MJX Reacher's action box."""
    env = reacher_common.environment()
    return reacher_model.spec(env.action_low, env.action_high)


def init(key: jax.Array, cfg: Config) -> model_based.Carry:
    return model_based.init(key, keys.carried_key(key), cfg, spec(cfg))


def episode(carry: model_based.Carry, cfg: Config) -> tuple[model_based.Carry, dict]:
    env = reacher_common.environment()
    state0, _ = env.reset(keys.reset_key(carry.seed_key, carry.episode), env.default_params())
    carry, metrics, final, _ = model_based.episode(carry, cfg, spec(cfg), env, state0)
    return carry, metrics | {
        "final_distance": jnp.linalg.norm(final.tip_minus_target),
        "init_qpos": state0.qpos,
        "init_qvel": state0.qvel,
    }


ERROR = "fingertip error (m)"  # the model error's name and unit

EXPERIMENT = Experiment(
    "reacher",
    Config,
    init,
    episode,
    lambda m, cfg: model_based_report.panels(m, "Reacher", ERROR, cfg.oracle_mean_return),
    lambda m, cfg: model_based_report.summary(m, ERROR, cfg.oracle_mean_return),
    environment=reacher_common.environment_record,
)

# the contract test's run, also tests/test_reacher_experiment.py's (one compile serves both): 5-step episodes
TINY = model_based.TINY | {"episode_length": 5}
