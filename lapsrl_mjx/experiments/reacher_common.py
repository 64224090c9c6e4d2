"""What every Reacher experiment shares: the MJX env, its episode length and the oracle's
mean return (:data:`ORACLE_MEAN_RETURN`, the reference of every Reacher agent's regret). Reset keys are
``experiments/keys.py``'s; the iCEM settings ``planners/icem.ICEMSettings``."""

from __future__ import annotations

import functools

import jax

# the oracle's mean return over the initial states (sweeps/reacher_oracle.toml, 50 seeds x 4 episodes)
ORACLE_MEAN_RETURN = -3.442638635635376
EPISODE_LENGTH = 50  # Reacher-v5's time limit


# MJX's sparse mass-matrix layout: the dense one's physics to float32 rounding, faster (docs/performance.md)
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
