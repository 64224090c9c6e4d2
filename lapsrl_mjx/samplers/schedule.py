"""The Langevin-sample schedule (paper Algorithm 3) and the LaPSRL tolerance (Algorithm 2).

Algorithm 3, with ``n = |D_l|`` data, LSI constant ``alpha``, smoothness ``L``, dimension ``d`` and
tolerated KL error ``eps``:

    eta = min(alpha / (16 sqrt(2) L^2 n^{3/2}),  3 alpha eps / (320 d L^2 n))
    k   = n / (alpha eta) * log(2 KL(rho_0 || nu) / eps)

Algorithm 2, line 3: ``eps_l = g(H, S, A) / (l Delta_max^2)`` in episode ``l`` (1-based).

:class:`Schedule` expresses the paper's practical choices (appendix "Experimental details"): ``alpha =
alpha_per_n * n``, ``L = alpha / n`` or a constant, the log term replaced by ``n`` or a constant, or a
fixed number of steps; the sampler applies the cap (``max_steps``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field

import jax
import jax.numpy as jnp

from lapsrl_mjx import settings

ALPHA_OVER_N = "alpha/n"  # L = alpha / n
ALGORITHM2 = "algorithm2"  # eps from Algorithm 2's tolerance
ALGORITHM3 = "algorithm3"  # the step size or number of steps of Algorithm 3's formula


def step_size(alpha, L, n, d, eps) -> jax.Array:
    """Algorithm 3, line 2: the largest permissible SARAH-LD step size (Kinoshita & Suzuki Cor. 2.1)."""
    n = jnp.maximum(jnp.asarray(n, jnp.float32), 1.0)
    a = jnp.asarray(alpha, jnp.float32)
    L2 = jnp.asarray(L, jnp.float32) ** 2
    first = a / (16.0 * math.sqrt(2.0) * L2 * n**1.5)
    second = 3.0 * a * jnp.asarray(eps, jnp.float32) / (320.0 * d * L2 * n)
    return jnp.minimum(first, second)


def num_steps(n, alpha, eta, log_term) -> jax.Array:
    """Algorithm 3, line 3: ``k = n / (alpha eta) * log_term`` (float; the sampler floors and caps it)."""
    n = jnp.maximum(jnp.asarray(n, jnp.float32), 1.0)
    return n / (jnp.asarray(alpha, jnp.float32) * jnp.asarray(eta, jnp.float32)) * log_term


def lapsrl_tolerance(episode, g, delta_max) -> jax.Array:
    """Algorithm 2, line 3: ``eps_l = g / (l Delta_max^2)`` for the 1-based episode index ``l``."""
    ep = jnp.maximum(jnp.asarray(episode, jnp.float32), 1.0)
    return jnp.asarray(g, jnp.float32) / (ep * jnp.asarray(delta_max, jnp.float32) ** 2)


@dataclasses.dataclass(frozen=True)
class Schedule:
    """Algorithm 3's settings (a config part, ``[schedule]`` in sweep files); calling it gives a step
    size and a number of steps. A setting that defaults to a formula takes its word or a number.

    Attributes:
        alpha_per_n: ``alpha = alpha_per_n * n`` (the paper evaluates 100n, 1000n, 10000n, ...); traced.
        L: ``"alpha/n"`` (the paper's continuous experiments) or a smoothness constant.
        log_term: ``"n"`` (the paper's bound on ``log(2 KL / eps)``) or a constant.
        eps: ``"algorithm2"`` (Algorithm 2's ``g / (l Delta_max^2)``) or a tolerated KL; traced.
        g: regret order ``g(H, S, A)`` for Algorithm 2.
        delta_max: maximal regret of one episode for Algorithm 2.
        fixed_steps: ``"algorithm3"`` (the formula's step count) or a fixed number of steps.
        step_size: ``"algorithm3"`` (the formula's) or a fixed step size.
    """

    alpha_per_n: float = field(default=1.0, metadata=settings.TRACED)
    L: float | str = field(default=ALPHA_OVER_N, metadata=settings.explicit((ALPHA_OVER_N,), 1e-12))
    log_term: float | str = field(default="n", metadata=settings.explicit(("n",), 1e-12))
    eps: float | str = field(default=ALGORITHM2, metadata=settings.traced_or_word(ALGORITHM2, 1e-12))
    g: float = field(default=1.0, metadata=settings.STRICT)
    delta_max: float = field(default=1.0, metadata=settings.STRICT)
    fixed_steps: int | str = field(default=ALGORITHM3, metadata=settings.explicit((ALGORITHM3,), 1))
    step_size: float | str = field(
        default=ALGORITHM3, metadata={"range": (1e-12, 1.0), "words": (ALGORITHM3,)}
    )

    def __post_init__(self):
        if self.fixed_steps == "schedule":  # the word of older sweep files
            object.__setattr__(self, "fixed_steps", ALGORITHM3)
        settings.check(self)

    def tolerance(self, episode) -> jax.Array | float:
        """``eps`` in ``episode``: Algorithm 2's for the word (or a group's NaN), else the number."""
        if isinstance(self.eps, str):
            return lapsrl_tolerance(episode, self.g, self.delta_max)
        if isinstance(self.eps, int | float):
            return self.eps
        eps = jnp.asarray(self.eps, jnp.float32)
        return jnp.where(jnp.isnan(eps), lapsrl_tolerance(episode, self.g, self.delta_max), eps)

    def __call__(self, n, d: int, episode) -> tuple[jax.Array, jax.Array]:
        """Step size and (uncapped, float) number of steps for ``n`` data in ``episode`` (1-based)."""
        nf = jnp.maximum(jnp.asarray(n, jnp.float32), 1.0)
        alpha = self.alpha_per_n * nf
        L = alpha / nf if self.L == ALPHA_OVER_N else jnp.asarray(self.L, jnp.float32)
        eps = self.tolerance(episode)
        eta = step_size(alpha, L, nf, d, eps)
        if self.fixed_steps != ALGORITHM3:
            steps = jnp.asarray(float(self.fixed_steps), jnp.float32)
        else:
            log_term = nf if self.log_term == "n" else jnp.asarray(float(self.log_term), jnp.float32)
            steps = num_steps(nf, alpha, eta, log_term)
        if self.step_size != ALGORITHM3:
            eta = jnp.asarray(self.step_size, jnp.float32)
        return eta, steps
