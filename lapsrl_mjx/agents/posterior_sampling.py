"""PLAN's posterior sample, for every experiment: exact PSRL or LaPSRL by SARAH-LD (paper Algorithm 2).

An experiment states its model once (``log_likelihood`` of one datum, and the exact conjugate
posterior draw for PSRL) and calls :func:`sample`; which branch runs is the config's ``agent``. The
check that a PSRL variant has the conjugate prior is ``LaPSRLConfig.validate`` (the sweep loader
calls it before anything runs). Both branches return the same pytree of metrics
(``agents.lapsrl.exact_info``), so the metrics of PSRL and LaPSRL variants line up.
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
    """One posterior sample of the model parameters.

    Args:
        key: PRNG key.
        cfg: the variant's settings (``cfg.agent`` picks the branch; static).
        previous: the last episode's sample (LaPSRL's chained start; gives the parameter shapes).
        data: the agent's data buffer.
        episode: 1-based episode index.
        log_likelihood: ``log_likelihood(theta, x)`` of one datum (LaPSRL).
        exact: ``exact(key, data) -> theta``, a draw from the exact posterior (PSRL).
        prior_when_empty: see ``agents.lapsrl.langevin_sample``.

    Returns:
        ``(theta, info)``, ``info`` with the keys of ``agents.lapsrl.exact_info``.
    """
    if cfg.agent == "psrl":
        return exact(key, data), lapsrl.exact_info()
    return lapsrl.langevin_sample(
        key, previous, data, episode, cfg, log_likelihood, prior_when_empty=prior_when_empty
    )
