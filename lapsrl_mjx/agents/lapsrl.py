"""LaPSRL's posterior-sampling step (paper Algorithm 2 with Algorithms 3 and 4), shared by experiments.

:class:`LaPSRLConfig` holds the settings every LaPSRL / PSRL variant of the paper has (agent, prior,
likelihood noise, initialisation and the Algorithm 3 schedule); an experiment's ``Config`` subclasses
it and adds its own fields (and may change defaults). :func:`langevin_sample` draws one sample with
SARAH-LD from the chained, prior or N(0, 1) start; :func:`exact_info` gives the same metric record
for the exact-posterior (PSRL) branch, so both branches return the same pytree.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import field
from typing import Any

import jax
import jax.numpy as jnp

from lapsrl_mjx.data import buffer
from lapsrl_mjx.models import priors
from lapsrl_mjx.samplers import sarah_ld
from lapsrl_mjx.samplers.schedule import Schedule

POS = {"range": (0.0, None)}
STRICT = {"range": (1e-12, None)}
INITS = ("chained", "prior", "standard_normal")


@dataclasses.dataclass(frozen=True)
class LaPSRLConfig:
    """Agent, model and schedule settings. Standard deviations throughout (not variances).

    Sentinel zeros keep every field a plain TOML scalar: ``L = 0`` is the paper's ``alpha / n``,
    ``log_term = 0`` its bound ``n``, ``eps = 0`` Algorithm 2's ``g / (l Delta_max^2)`` and
    ``fixed_steps = 0`` the Algorithm 3 formula.
    """

    agent: str = field(default="lapsrl", metadata={"choices": ("psrl", "lapsrl")})
    likelihood_std: float = field(default=0.5, metadata=STRICT)
    prior: str = field(default="gaussian", metadata={"choices": ("gaussian", "mixture")})
    prior_mean: float = 0.0
    prior_std: float = field(default=1.0, metadata=STRICT)
    mixture_weight: float = field(default=0.5, metadata={"range": (0.0, 1.0)})  # weight of component 1
    mixture_mean1: float = 0.0
    mixture_std1: float = field(default=1.0, metadata=STRICT)
    mixture_mean2: float = 1.0
    mixture_std2: float = field(default=0.5, metadata=STRICT)
    init: str = field(default="chained", metadata={"choices": INITS})
    alpha_per_n: float = field(default=1.0, metadata=STRICT)
    L: float = field(default=0.0, metadata=POS)
    log_term: float = field(default=0.0, metadata=POS)
    eps: float = field(default=0.0, metadata=POS)
    g: float = field(default=1.0, metadata=STRICT)
    delta_max: float = field(default=1.0, metadata=STRICT)
    fixed_steps: int = field(default=0, metadata={"range": (0, None)})
    max_steps: int = field(default=20_000, metadata={"range": (1, None)})

    def prior_record(self) -> priors.Prior:
        if self.prior == "gaussian":
            return priors.Gaussian(self.prior_mean, self.prior_std)
        w = self.mixture_weight
        return priors.Mixture(
            (w, 1.0 - w), (self.mixture_mean1, self.mixture_mean2), (self.mixture_std1, self.mixture_std2)
        )

    def schedule(self) -> Schedule:
        return Schedule(
            alpha_per_n=self.alpha_per_n,
            L=self.L or None,
            log_term=self.log_term or "n",
            eps=self.eps or None,
            g=self.g,
            delta_max=self.delta_max,
            fixed_steps=self.fixed_steps or None,
        )


def exact_info() -> dict[str, jax.Array]:
    """The sampler-metric record of an exact posterior draw (no Langevin steps)."""
    zero = jnp.zeros((), jnp.int32)
    return {
        "grad_evals": zero,
        "langevin_steps": zero,
        "requested_steps": jnp.zeros((), jnp.float32),
        "capped": jnp.zeros((), bool),
        "step_size": jnp.zeros((), jnp.float32),
    }


def langevin_sample(
    key: jax.Array,
    previous: Any,
    data: buffer.Buffer,
    episode: jax.Array,
    cfg: LaPSRLConfig,
    log_likelihood: Callable[[Any, Any], jax.Array],
) -> tuple[Any, dict[str, jax.Array]]:
    """Algorithm 2, lines 3-10: one LaPSRL posterior sample by SARAH-LD.

    Args:
        key: PRNG key.
        previous: the last episode's sample (the chained start; also gives the parameter shapes).
        data: the agent's data buffer.
        episode: 1-based episode index ``l`` (Algorithm 2's tolerance uses it).
        cfg: the settings.
        log_likelihood: ``log_likelihood(theta, x)`` of one datum.

    Returns:
        ``(theta, info)`` with ``info`` as in :func:`exact_info`.
    """
    k_init, k_chain = jax.random.split(key)
    prior = cfg.prior_record()
    if cfg.init == "chained":
        rho0 = previous
    elif cfg.init == "prior":
        rho0 = priors.sample_prior(k_init, prior, previous)
    else:  # Cartpole in the paper: "In each sampling step, we start with an initial sample from N(0,1)"
        rho0 = priors.sample_prior(k_init, priors.Gaussian(0.0, 1.0), previous)
    dim = sum(x.size for x in jax.tree.leaves(previous))
    eta, steps = cfg.schedule()(data.count, dim, episode)
    theta, info = sarah_ld.sample(
        k_chain,
        log_likelihood,
        lambda th: priors.log_prior(prior, th),
        data.data,
        data.count,
        rho0,
        step_size=eta,
        num_steps=steps,
        max_steps=cfg.max_steps,
    )
    return theta, {
        "grad_evals": info.grad_evals,
        "langevin_steps": info.num_steps,
        "requested_steps": info.requested_steps,
        "capped": info.capped,
        "step_size": eta,
    }
