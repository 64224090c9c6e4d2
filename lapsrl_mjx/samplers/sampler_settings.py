"""The ``sampler`` part of a config (``[sampler]`` in sweep files): how a SARAH-LD chain runs, and the two
performance details that are not settings (:func:`gradient_blocks`, :func:`epoch_unroll`)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any

import jax

from lapsrl_mjx import settings

SQRT_N, SQRT_CAPACITY = "sqrt_n", "sqrt_capacity"
KERNELS = ("xla", "manual_difference", "auto")  # SamplerSettings.kernel
# SamplerSettings.draws: when an unrolled block of the epoch's loop draws its random numbers
STEP, BLOCK = "step", "block"
DRAWS = (STEP, BLOCK)


@dataclasses.dataclass(frozen=True)
class SamplerSettings:
    """How the chain runs (a config part, ``[sampler]`` in sweep files); all structure, none traced.

    Attributes:
        max_steps: the static cap on a chain's steps (the schedule's count is clipped to it).
        epoch_length: SARAH's ``m``: ``"sqrt_n"`` (the paper, per chain), ``"sqrt_capacity"`` (one ``m``
            for every seed: vmapped chains run in lock-step) or a number.
        kernel: ``"xla"`` (``jax.grad``'s gradients, the reference), ``"manual_difference"`` (the MLP
            model's Gaussian log-likelihood gradient written out, ``models/mlp_grad.py``, the minibatch
            difference in one pass; the same chain to float32 rounding) or ``"auto"``: the latter on an
            accelerator, where it is faster, ``"xla"`` on the CPU.
        draws: ``"step"`` or ``"block"``: an unrolled block of the epoch's loop (an accelerator's,
            :func:`epoch_unroll`) draws its minibatch rows and noise step by step or all at once before
            its steps; the same random numbers, fewer kernel launches.
    """

    max_steps: int = field(default=20_000, metadata=settings.POSITIVE)
    epoch_length: int | str = field(default=SQRT_N, metadata=settings.explicit((SQRT_N, SQRT_CAPACITY), 1))
    kernel: str = field(default="xla", metadata={"choices": KERNELS})
    draws: str = field(default=STEP, metadata={"choices": DRAWS})

    def __post_init__(self):
        settings.check(self)

    def kernel_on(self, backend: str | None = None) -> str:
        """:attr:`kernel` with ``"auto"`` resolved for ``backend`` (``None``: the one that traces)."""
        if self.kernel != "auto":
            return self.kernel
        return "xla" if (backend or jax.default_backend()) == "cpu" else "manual_difference"

    def options(self, capacity: int, dim: int) -> dict[str, Any]:
        """Keyword arguments of :func:`sample` for a buffer of ``capacity`` rows and ``dim`` parameters."""
        if self.epoch_length == SQRT_N:
            m = None
        elif self.epoch_length == SQRT_CAPACITY:
            m = max(1, math.isqrt(max(capacity - 1, 0)) + 1)
        else:
            m = self.epoch_length
        return {
            "max_steps": self.max_steps,
            "epoch_length": m,
            "grad_block": gradient_blocks(capacity, dim),
            "unroll": epoch_unroll(),
            "draws": self.draws,
        }


# A full gradient is one masked sum up to capacity x parameters of 2^24 (the bandit, Cartpole); beyond it
# (the Reacher's MLP) ten blocks, only those holding data: early episodes pay for the rows they have.
WHOLE_SUM_WORK = 2**24
GRADIENT_BLOCKS = 10
# Minibatch steps per iteration of the epoch's loop on an accelerator (fewer launches); 1 on the CPU.
ACCELERATOR_UNROLL = 8


def gradient_blocks(capacity: int, dim: int) -> int | None:
    """``grad_block`` of :func:`sample` for ``capacity`` rows and ``dim`` parameters (``None``: one sum)."""
    if capacity * dim <= WHOLE_SUM_WORK:
        return None
    return -(-capacity // GRADIENT_BLOCKS)


def epoch_unroll(backend: str | None = None) -> int:
    """``unroll`` of :func:`sample` on ``backend`` (``None``: the one that traces the program)."""
    return 1 if (backend or jax.default_backend()) == "cpu" else ACCELERATOR_UNROLL
