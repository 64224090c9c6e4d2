"""PLAN's posterior sample of the bandit and Cartpole: exact PSRL or LaPSRL by SARAH-LD (paper Algorithm 2),
as the config's ``agent`` says; both return the metrics of ``agents.lapsrl.exact_info`` (so they line up).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax

from lapsrl_mjx.agents import lapsrl
from lapsrl_mjx.data import buffer


def sample(
    key: jax.Array,
    cfg: lapsrl.LaPSRLConfig,
    previous: Any,
    data: buffer.Buffer,
    episode: jax.Array,
    *,
    log_likelihood: Callable[[Any, Any], jax.Array],
    exact: Callable[[jax.Array, buffer.Buffer], Any],
    prior_when_empty: bool = False,
) -> tuple[Any, dict[str, jax.Array]]:
    """One posterior sample ``(theta, info)``: ``exact(key, data)`` for PSRL, else
    ``agents.lapsrl.langevin_sample`` from ``previous`` (the last sample) with the one-datum
    ``log_likelihood``; ``episode`` is 1-based."""
    if cfg.agent == "psrl":
        return exact(key, data), lapsrl.exact_info()
    return lapsrl.langevin_sample(
        key, previous, data, episode, cfg, log_likelihood, prior_when_empty=prior_when_empty
    )
