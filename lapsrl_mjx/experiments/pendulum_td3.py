"""TD3 (CleanRL's settings, ``experiments/reacher_td3.py``) on Pendulum-v1: the model-free baseline of
``experiments/pendulum.py``. The runner's unit is one episode of 200 steps; the torque box [-2, 2] is the
env's. Regret is against the Pendulum oracle's mean return (``oracle_mean_return``)."""

from __future__ import annotations

import dataclasses
from dataclasses import field

from lapsrl_mjx.experiments import reacher_rl, reacher_td3
from lapsrl_mjx.experiments.pendulum import ORACLE_MEAN_RETURN


@dataclasses.dataclass(frozen=True)
class Config(reacher_td3.Config):
    env: str = field(default="pendulum", metadata={"choices": reacher_rl.ENVS})
    oracle_mean_return: float = ORACLE_MEAN_RETURN


EXPERIMENT = reacher_td3.EXPERIMENT._replace(name="pendulum_td3", config=Config)

# tests/test_contract.py's run: learning starts inside the first 200-step episode
TINY = {"episodes": 2, "hidden": 8, "buffer_size": 500, "batch_size": 8, "learning_starts": 100}
