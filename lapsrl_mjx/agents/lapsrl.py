"""LaPSRL's posterior-sampling step (paper Algorithm 2 with Algorithms 3 and 4), shared by experiments.

:class:`LaPSRLConfig` holds what the bandit's and Cartpole's variants share (agent, initialisation,
likelihood noise, and the prior, schedule and sampler parts); an experiment's ``Config`` subclasses it,
adds its own fields and may give the parts other defaults.
:func:`langevin_sample` draws one sample with SARAH-LD from the chained, prior or N(0, 1) start;
:func:`exact_info` gives the same metric record for the exact-posterior (PSRL) branch, so both
branches return the same pytree. The dispatch between the two lives in ``agents/posterior_sampling.py``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import field
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from lapsrl_mjx import settings
from lapsrl_mjx.data import buffer
from lapsrl_mjx.models import priors
from lapsrl_mjx.samplers import sarah_ld
from lapsrl_mjx.samplers.sampler_settings import SamplerSettings
from lapsrl_mjx.samplers.schedule import Schedule

INITS = ("chained", "prior", "standard_normal")


@dataclasses.dataclass(frozen=True)
class LaPSRLConfig:
    """What the bandit's and Cartpole's variants share: the agent, the chain's start, the likelihood
    noise and three parts, the prior (``models/priors.py``), Algorithm 3's schedule
    (``samplers/schedule.py``) and the sampler's settings (``samplers/sampler_settings.py``). An experiment's
    ``Config`` adds its own fields and may give a part other defaults (a ``default_factory``).
    Standard deviations throughout (not variances).

    Attributes:
        agent: ``"lapsrl"`` (SARAH-LD) or ``"psrl"`` (the exact conjugate posterior).
        init: the chain's start: ``"chained"`` (the last sample), ``"prior"`` (a prior draw) or
            ``"standard_normal"`` (N(0, 1), the paper's Cartpole).
        likelihood_std: the likelihood's noise.
    """

    # PSRL needs the conjugate prior; experiments whose exact posterior also needs a zero prior mean
    # (Bayesian linear regression) set this to True
    PSRL_ZERO_MEAN: ClassVar[bool] = False

    agent: str = field(default="lapsrl", metadata={"choices": ("psrl", "lapsrl")})
    init: str = field(default="chained", metadata={"choices": INITS})
    likelihood_std: float = field(default=0.5, metadata=settings.STRICT)
    prior: priors.PriorSettings = field(default_factory=priors.PriorSettings)
    schedule: Schedule = field(default_factory=Schedule)
    sampler: SamplerSettings = field(default_factory=SamplerSettings)

    def __post_init__(self):
        settings.check(self)

    def validate(self) -> str | None:
        """The PSRL/LaPSRL combination check: ``None`` or a message."""
        if self.agent == "psrl":
            if self.prior.kind != "gaussian":
                return "exact PSRL needs the conjugate prior: prior.kind must be 'gaussian'"
            if self.PSRL_ZERO_MEAN and self.prior.mean != 0.0:
                return "exact PSRL (Bayesian linear regression) needs prior.mean = 0"
        if self.sampler.kernel != "xla":
            kernel = self.sampler.kernel
            return f"sampler.kernel {kernel!r} is the MLP model's (the Reacher's); here only 'xla'"
        return None


def exact_info() -> dict[str, jax.Array]:
    """The sampler-metric record of an exact posterior draw (no Langevin steps, always finite)."""
    zero = jnp.zeros((), jnp.int32)
    return {
        "grad_evals": zero,
        "langevin_steps": zero,
        "requested_steps": jnp.zeros((), jnp.float32),
        "capped": jnp.zeros((), bool),
        "step_size": jnp.zeros((), jnp.float32),
        "nonfinite": jnp.zeros((), bool),
    }


def langevin_sample(
    key: jax.Array,
    previous: Any,
    data: buffer.Buffer,
    episode: jax.Array,
    cfg: Any,
    log_likelihood: Callable[[Any, Any], jax.Array],
    *,
    init: str | None = None,
    prior_when_empty: bool = False,
    kernel_options: dict[str, Any] | None = None,
) -> tuple[Any, dict[str, jax.Array]]:
    """Algorithm 2, lines 3-10: one LaPSRL posterior sample by SARAH-LD.

    If the chain's last iterate has a non-finite entry, ``previous`` is returned in its place (the
    agent keeps acting on its last sample) and ``info["nonfinite"]`` is true.

    Args:
        key: PRNG key.
        previous: the last episode's sample (the chained start; also gives the parameter shapes).
        data: the agent's data buffer.
        episode: 1-based episode index ``l`` (Algorithm 2's tolerance uses it).
        cfg: the settings: a config with the parts ``prior``, ``schedule`` and ``sampler``.
        log_likelihood: ``log_likelihood(theta, x)`` of one datum.
        init: the chain's start (:data:`INITS`); ``None``: the config's ``init``, or ``"chained"`` for a
            config without one (the Reacher's).
        prior_when_empty: with no data (``data.count == 0``) return a draw from the prior and take no
            Langevin step (the chain's target is then the prior itself); otherwise the chain runs.
        kernel_options: more keyword arguments of ``sarah_ld.sample``: ``loglik_grad`` and
            ``loglik_grad_difference``, the model's own batched gradient of the log-likelihood (e.g.
            ``models/mlp_grad.py``'s; without them ``jax.grad`` of ``log_likelihood``); they replace the
            sampler settings' options of the same name.

    Returns:
        ``(theta, info)`` with ``info`` as in :func:`exact_info`.
    """
    k_init, k_chain = jax.random.split(key)
    init = getattr(cfg, "init", "chained") if init is None else init
    prior = cfg.prior.record()
    if init == "chained":
        rho0 = previous
    elif init == "prior":
        rho0 = priors.sample_prior(k_init, prior, previous)
    else:  # Cartpole in the paper: "In each sampling step, we start with an initial sample from N(0,1)"
        rho0 = priors.sample_prior(k_init, priors.Gaussian(0.0, 1.0), previous)
    dim = sum(x.size for x in jax.tree.leaves(previous))
    eta, steps = cfg.schedule(data.count, dim, episode)
    empty = data.count == 0
    if prior_when_empty:
        steps = jnp.where(empty, 0.0, steps)
    theta, info = sarah_ld.sample(
        k_chain,
        log_likelihood,
        lambda th: priors.log_prior(prior, th),
        data.data,
        data.count,
        rho0,
        step_size=eta,
        num_steps=steps,
        **{**cfg.sampler.options(buffer.capacity(data), dim), **(kernel_options or {})},
    )
    if prior_when_empty:
        draw = rho0 if init == "prior" else priors.sample_prior(k_init, prior, previous)
        theta = jax.tree.map(lambda d, t: jnp.where(empty, d, t), draw, theta)
    flat, _ = ravel_pytree(theta)
    nonfinite = ~jnp.all(jnp.isfinite(flat))
    theta = jax.tree.map(lambda old, new: jnp.where(nonfinite, old, new), previous, theta)
    return theta, {
        "grad_evals": info.grad_evals,
        "langevin_steps": info.num_steps,
        "requested_steps": info.requested_steps,
        "capped": info.capped,
        "step_size": eta,
        "nonfinite": nonfinite,
    }
