"""LaPSRL's posterior-sampling step (paper Algorithm 2 with Algorithms 3 and 4), shared by experiments.

:class:`LaPSRLConfig` holds the settings every LaPSRL / PSRL variant of the paper has (agent, prior,
likelihood noise, initialisation, the Algorithm 3 schedule and the sampler's loop options); an
experiment's ``Config`` subclasses it and adds its own fields (and may change defaults).
:func:`langevin_sample` draws one sample with SARAH-LD from the chained, prior or N(0, 1) start;
:func:`exact_info` gives the same metric record for the exact-posterior (PSRL) branch, so both
branches return the same pytree. The dispatch between the two lives in ``agents/posterior_sampling.py``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import field
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from lapsrl_mjx.data import buffer
from lapsrl_mjx.models import priors
from lapsrl_mjx.samplers import sarah_ld
from lapsrl_mjx.samplers.schedule import Schedule

STRICT = {"range": (1e-12, None)}
# a positive number that enters the episode only through traced arithmetic: variants that differ in such
# numbers alone run as one program (runner.groups)
TRACED = {**STRICT, "traced": True}
INITS = ("chained", "prior", "standard_normal")


def _explicit(words: tuple[str, ...], lo: float) -> dict:
    """Metadata of a setting that is a number ``>= lo`` or one of ``words`` (the sweep loader checks it)."""
    return {"range": (lo, None), "words": words}


# the settings that name a formula or take a number: field -> (words, smallest number)
EXPLICIT = {
    "L": (("alpha/n",), 1e-12),
    "log_term": (("n",), 1e-12),
    "eps": (("algorithm2",), 1e-12),
    "fixed_steps": (("schedule",), 1),
    "epoch_length": (("sqrt_n", "sqrt_capacity"), 1),
    "grad_block": (("capacity",), 1),
}


@dataclasses.dataclass(frozen=True)
class LaPSRLConfig:
    """Agent, model, schedule and sampler settings. Standard deviations throughout (not variances).

    Settings that default to one of the paper's formulas take a word or a number:

    * ``L``: ``"alpha/n"`` (the paper's continuous experiments) or a smoothness constant;
    * ``log_term``: ``"n"`` (the paper's bound on ``log(2 KL / eps)``) or a constant;
    * ``eps``: ``"algorithm2"`` (Algorithm 2's ``g / (l Delta_max^2)``) or a tolerated KL;
    * ``fixed_steps``: ``"schedule"`` (Algorithm 3's step count) or a fixed number of steps;
    * ``epoch_length``: SARAH's ``m``: ``"sqrt_n"`` (the paper, per chain), ``"sqrt_capacity"``
      (one ``m`` for every seed: vmapped chains run in lock-step) or a number;
    * ``grad_block``: full gradients over ``"capacity"`` (one masked sum) or over blocks of this many
      rows, only those holding data (same value up to float32 summation order).

    ``sampler_unroll`` runs that many minibatch steps per iteration of the nested loop (the same chain,
    fewer loop iterations).
    """

    # PSRL needs the conjugate prior; experiments whose exact posterior also needs a zero prior mean
    # (Bayesian linear regression) set this to True
    PSRL_ZERO_MEAN: ClassVar[bool] = False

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
    alpha_per_n: float = field(default=1.0, metadata=TRACED)
    L: float | str = field(default="alpha/n", metadata=_explicit(*EXPLICIT["L"]))
    log_term: float | str = field(default="n", metadata=_explicit(*EXPLICIT["log_term"]))
    eps: float | str = field(default="algorithm2", metadata=_explicit(*EXPLICIT["eps"]))
    g: float = field(default=1.0, metadata=STRICT)
    delta_max: float = field(default=1.0, metadata=STRICT)
    fixed_steps: int | str = field(default="schedule", metadata=_explicit(*EXPLICIT["fixed_steps"]))
    max_steps: int = field(default=20_000, metadata={"range": (1, None)})
    epoch_length: int | str = field(default="sqrt_n", metadata=_explicit(*EXPLICIT["epoch_length"]))
    grad_block: int | str = field(default="capacity", metadata=_explicit(*EXPLICIT["grad_block"]))
    sampler_unroll: int = field(default=1, metadata={"range": (1, 64)})

    def __post_init__(self):
        problem = explicit_setting_error(self)
        if problem:
            raise ValueError(problem)

    def validate(self) -> str | None:
        """The PSRL/LaPSRL combination check (the sweep loader calls it): ``None`` or a message."""
        if self.agent == "psrl":
            if self.prior != "gaussian":
                return "exact PSRL needs the conjugate prior: prior must be 'gaussian'"
            if self.PSRL_ZERO_MEAN and self.prior_mean != 0.0:
                return "exact PSRL (Bayesian linear regression) needs prior_mean = 0"
        return None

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
            L=None if self.L == "alpha/n" else self.L,
            log_term=self.log_term,
            eps=None if self.eps == "algorithm2" else self.eps,
            g=self.g,
            delta_max=self.delta_max,
            fixed_steps=None if self.fixed_steps == "schedule" else self.fixed_steps,
        )

    def sampler_options(self, capacity: int) -> dict[str, Any]:
        """Keyword arguments of ``sarah_ld.sample`` for a buffer of ``capacity`` rows."""
        if self.epoch_length == "sqrt_n":
            m = None
        elif self.epoch_length == "sqrt_capacity":
            m = max(1, math.isqrt(max(capacity - 1, 0)) + 1)
        else:
            m = self.epoch_length
        block = None if self.grad_block == "capacity" else self.grad_block
        return {
            "epoch_length": m,
            "grad_block": block,
            "unroll": self.sampler_unroll,
        }


def explicit_setting_error(cfg: Any) -> str | None:
    """``None``, or a one-line message for the first setting of :data:`EXPLICIT` that is neither one of
    its words nor a number in range (a bool, an unknown word, zero or a negative number)."""
    for name, (words, lo) in EXPLICIT.items():
        value = getattr(cfg, name)
        if isinstance(value, str):
            if value not in words:
                return f"{name}: must be a number or one of {', '.join(map(repr, words))}, got {value!r}"
        elif isinstance(value, bool) or not isinstance(value, int | float) or value < lo:
            want = "an integer" if isinstance(lo, int) else "a number"
            return f"{name}: must be {want} >= {lo} or one of {', '.join(map(repr, words))}, got {value!r}"
        elif isinstance(lo, int) and not isinstance(value, int):
            return f"{name}: must be an integer or one of {', '.join(map(repr, words))}, got {value!r}"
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
    cfg: LaPSRLConfig,
    log_likelihood: Callable[[Any, Any], jax.Array],
    *,
    prior_when_empty: bool = False,
    step_size: float | None = None,
    loglik_grad: Callable | None = None,
) -> tuple[Any, dict[str, jax.Array]]:
    """Algorithm 2, lines 3-10: one LaPSRL posterior sample by SARAH-LD.

    If the chain's last iterate has a non-finite entry, ``previous`` is returned in its place (the
    agent keeps acting on its last sample) and ``info["nonfinite"]`` is true.

    Args:
        key: PRNG key.
        previous: the last episode's sample (the chained start; also gives the parameter shapes).
        data: the agent's data buffer.
        episode: 1-based episode index ``l`` (Algorithm 2's tolerance uses it).
        cfg: the settings.
        log_likelihood: ``log_likelihood(theta, x)`` of one datum.
        prior_when_empty: with no data (``data.count == 0``) return a draw from the prior and take no
            Langevin step (the chain's target is then the prior itself); otherwise the chain runs.
        step_size: a fixed step size in place of Algorithm 3's (the number of steps still comes from
            the schedule); ``None`` for the schedule's.
        loglik_grad: the model's own batched gradient of the log-likelihood (``sarah_ld.build_kernel``);
            ``None``: ``jax.grad`` of ``log_likelihood``.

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
    if step_size is not None:
        eta = jnp.asarray(step_size, jnp.float32)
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
        max_steps=cfg.max_steps,
        loglik_grad=loglik_grad,
        **cfg.sampler_options(buffer.capacity(data)),
    )
    if prior_when_empty:
        draw = rho0 if cfg.init == "prior" else priors.sample_prior(k_init, prior, previous)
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
