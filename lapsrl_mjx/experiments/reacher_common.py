"""What every Reacher experiment shares: the iCEM settings, the MJX env and each episode's reset key.

* :class:`ICEMSettings`: ONE definition of the iCEM settings (defaults and ranges), the ``planner``
  part of the oracle's (``reacher_oracle``) and LaPSRL's (``reacher``) configs;
  :meth:`ICEMSettings.config` builds the planner's :class:`~lapsrl_mjx.planners.icem.ICEMConfig`.
* :data:`ORACLE_MEAN_RETURN`: the oracle's mean return, the reference of every Reacher agent's regret.
* :func:`reset_key`: episode ``e`` of the seed whose runner key is ``seed_key`` starts from
  ``env.reset(reset_key(seed_key, e))``, whatever the experiment and however many episodes it runs,
  so the oracle and every agent of one base seed meet the same initial states.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import field

import jax

from lapsrl_mjx import settings
from lapsrl_mjx.planners import icem

# iCEM in the true MJX dynamics, its mean return over the initial-state distribution: the "oracle return"
# of the reacher_oracle sweep (sweeps/reacher_oracle.toml, 50 seeds x 4 episodes, docs/experiments.md),
# written here so that a run never reads a results file
ORACLE_MEAN_RETURN = -3.442638635635376
EPISODE_LENGTH = 50  # Reacher-v5's time limit
RESET_STREAM = 0x5E7  # fold_in tag of the reset-key stream (other streams split the carried key)
OTHER_STREAM = 0


@dataclasses.dataclass(frozen=True)
class ICEMSettings:
    """iCEM settings of the Reacher experiments (a config part, ``[planner]`` in sweep files).

    The paper fixes iterations (8), population (48) and elites (5); horizon 20, beta 2 and init_std
    0.1 (the reference iCEM's 0.5 makes the executed first actions noisy: gear 200 needs only small
    controls) are ours, chosen on CPU runs recorded in docs/experiments.md ("iCEM and the oracle").
    """

    horizon: int = field(default=20, metadata={"range": (2, 200)})
    iterations: int = field(default=8, metadata={"range": (1, 100)})
    population: int = field(default=48, metadata={"range": (4, 10_000)})
    elites: int = field(default=5, metadata={"range": (2, 1000)})
    gamma: float = field(default=1.25, metadata={"range": (1.0, None)})
    beta: float = field(default=2.0, metadata={"range": (0.0, None)})
    keep_fraction: float = field(default=0.3, metadata={"range": (0.0, 1.0)})
    alpha: float = field(default=0.1, metadata={"range": (0.0, 0.999)})  # iCEM momentum (not the LSI alpha)
    init_std: float = field(default=0.1, metadata={"range": (1e-6, None)})

    def __post_init__(self):
        settings.check(self)

    def validate(self) -> str | None:
        if self.elites > self.population:
            return f"elites ({self.elites}) must not exceed population ({self.population})"
        return None

    def config(self) -> icem.ICEMConfig:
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


# MJX's sparse mass-matrix layout: the same physics as the dense one to float32 rounding (both pass the
# Gymnasium equality tests), 15-17% faster an env step and in iCEM's planning on an H100, 13% faster in
# the planning on the CPU, compiled as fast (docs/performance.md)
JACOBIAN = "sparse"


@functools.lru_cache(maxsize=1)
def environment():
    """The MJX Reacher (its model is compiled once per process) with the env's default solver and
    the sparse mass-matrix layout (:data:`JACOBIAN`).

    Built eagerly even when first called inside a trace (``ensure_compile_time_eval``): arrays that
    ``Reacher()`` makes with jnp ops inside the first jit trace made a second ``lower().compile()``
    of the same chunk (the runner's next variant or run in one process) fail with "Computation
    compiled for 475 inputs but called with 13" on jax 0.10.2.
    """
    from lapsrl_mjx.envs.reacher import Reacher

    with jax.ensure_compile_time_eval():
        return Reacher(jacobian=JACOBIAN)


def environment_record(cfg=None) -> dict:
    """What a run's ``summary.json`` records of :func:`environment`: the mass-matrix layout (the runs
    made before the experiments took the sparse one were dense; both are the same physics)."""
    return {"mjx_jacobian": JACOBIAN}


def reset_key(seed_key: jax.Array, episode: jax.Array | int) -> jax.Array:
    """The key of ``env.reset`` in episode ``episode`` (0-based) of the seed keyed ``seed_key``."""
    return jax.random.fold_in(jax.random.fold_in(seed_key, RESET_STREAM), episode)


def carried_key(seed_key: jax.Array) -> jax.Array:
    """The root of a seed's other randomness (planner, sampler), independent of the reset stream."""
    return jax.random.fold_in(seed_key, OTHER_STREAM)
