"""Beyond the paper: model-based LaPSRL on Gymnasium's Pendulum-v1 swing-up.

The agent is the Reacher's (``agents/model_based.py``: chained SARAH-LD on an MLP transition model, iCEM
in the sampled model with the known reward); this module gives it the pendulum (``envs/pendulum.py``, the
model spec of ``envs/pendulum_model.py``: features ``[cos, sin, theta_dot / 8, u / 2]``, the normalised
change of ``(theta, theta_dot)`` as target, the torque box ``[-2, 2]``). Each episode resets from
``keys.reset_key(seed_key, episode)``, the state the oracle (``pendulum_oracle``) meets in that seed and
episode, so the two pair into a same-state regret.

Metrics per episode: the agent's (``model_error`` is the one-step angle error, rad), ``init_state [2]`` and
``final_cos`` (cosine of the last angle: 1 is upright).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import field

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx.agents import model_based
from lapsrl_mjx.envs import pendulum, pendulum_model
from lapsrl_mjx.experiments import keys, model_based_report
from lapsrl_mjx.experiments.base import Experiment, Panel
from lapsrl_mjx.models import dynamics
from lapsrl_mjx.planners import icem
from lapsrl_mjx.samplers.sampler_settings import SamplerSettings
from lapsrl_mjx.samplers.schedule import Schedule

EPISODE_LENGTH = int(pendulum.PendulumParams().max_steps)  # Pendulum-v1's time limit
# the iCEM oracle's mean return over the reset distribution (sweeps/pendulum_oracle.toml, 50 seeds x 30)
ORACLE_MEAN_RETURN = -157.26264439924557
ERROR = "angle error (rad)"  # the model error's name and unit


@dataclasses.dataclass(frozen=True)
class Config(model_based.Config):
    """One LaPSRL Pendulum variant: the agent's settings with this experiment's defaults
    (docs/experiments.md, "Pendulum-v1": each choice and its reason)."""

    episodes: int = field(default=30, metadata={"range": (1, None)})
    episode_length: int = field(default=EPISODE_LENGTH, metadata={"range": (1, 1000)})
    schedule: Schedule = field(default_factory=lambda: Schedule(alpha_per_n=4.0, eps=1e6, fixed_steps=20_000))
    sampler: SamplerSettings = field(default_factory=lambda: SamplerSettings(max_steps=20_000))
    model: dynamics.ModelSettings = field(default_factory=lambda: dynamics.ModelSettings(hidden=64))
    planner: icem.ICEMSettings = field(default_factory=lambda: icem.ICEMSettings(horizon=30, init_std=0.5))


@functools.lru_cache(maxsize=1)
def environment() -> pendulum.Pendulum:
    return pendulum.Pendulum()


def spec(cfg: Config) -> dynamics.ModelSpec:
    return pendulum_model.spec(environment())


def init(key: jax.Array, cfg: Config) -> model_based.Carry:
    return model_based.init(key, keys.carried_key(key), cfg, spec(cfg))


def episode(carry: model_based.Carry, cfg: Config) -> tuple[model_based.Carry, dict]:
    env = environment()
    state0, _ = env.reset(keys.reset_key(carry.seed_key, carry.episode), env.default_params())
    carry, metrics, final, _ = model_based.episode(carry, cfg, spec(cfg), env, state0)
    return carry, metrics | {"init_state": state0.vector, "final_cos": jnp.cos(final.vector[0])}


def summary(metrics: dict[str, np.ndarray], cfg: Config) -> dict[str, float]:
    upright = float((metrics["final_cos"][:, -1] > 0.95).mean())
    return model_based_report.summary(metrics, ERROR, ORACLE_MEAN_RETURN) | {
        "upright at the end (share)": upright
    }


def panels(metrics: dict[str, np.ndarray], cfg: Config) -> list[Panel]:
    return model_based_report.panels(metrics, "Pendulum", ERROR, ORACLE_MEAN_RETURN)


EXPERIMENT = Experiment("pendulum", Config, init, episode, panels, summary)

# tests/test_contract.py's run: 8-step episodes
TINY = model_based.TINY | {"episode_length": 8}
