"""The ``sampler`` part of a config (``[sampler]`` in sweep files): how a SARAH-LD chain runs.

All structure, none traced: the step cap, SARAH's epoch length, the kernel that takes the minibatch steps
and when an unrolled block draws its random numbers; and the two performance details that are not
settings, chosen for the buffer and the model (:func:`gradient_blocks`, :func:`epoch_unroll`).
"""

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

    Two performance details are not settings: :meth:`options` chooses them for the buffer and the model
    (:func:`gradient_blocks`, :func:`epoch_unroll`); ``sample`` keeps them as arguments for benchmarks.

    Attributes:
        max_steps: the static cap on a chain's steps (the schedule's count is clipped to it).
        epoch_length: SARAH's ``m``: ``"sqrt_n"`` (the paper, per chain), ``"sqrt_capacity"`` (one
            ``m`` for every seed: vmapped chains run in lock-step) or a number.
        kernel: ``"xla"`` (the minibatch steps as XLA ops with ``jax.grad``'s gradients, the
            reference) or ``"manual_difference"`` (the MLP model's, with a Gaussian likelihood: the
            Reacher's; its log-likelihood gradient written out, ``models/mlp_grad.py``, the minibatch
            difference formed inside one pass over its rows, the thin layers multiply-and-reduce on a
            GPU; the same chain up to float32 rounding). ``"auto"``: ``"manual_difference"`` on an
            accelerator, where it is the fastest, ``"xla"`` on the CPU, where the hand-written gradient is
            the slower (docs/performance.md, "The hand-written gradient, the four variants as one
            program" and "The minibatch difference in one pass").
        draws: when the minibatch steps of an unrolled block of the epoch's loop (on an accelerator,
            :func:`epoch_unroll`) draw their minibatches and noise: ``"step"``, each step its own;
            ``"block"``, the block's minibatch rows and noise at once before its steps. The same random
            numbers, so the same chain up to float32 rounding; fewer kernel launches a step. Nothing
            changes where the loop is not unrolled (the CPU).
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


# A full gradient over the whole buffer is one masked sum while it is small: capacity x parameters up to
# 2^24 (the bandit's 2 x 2,000, Cartpole's 20 x 20,000: blocks changed nothing there on an H100). Beyond
# it (the Reacher's MLP, ~18k parameters x 5,000 rows) the sum runs over ten blocks, only those holding
# data: early episodes pay for the rows they have, not the buffer.
WHOLE_SUM_WORK = 2**24
GRADIENT_BLOCKS = 10
# Minibatch steps per iteration of the epoch's loop on an accelerator: 8 took 14-16% off a step for 1
# and 50 chains on an H200 (against 1; 16 gained at most 1.4% more, the same chains: docs/performance.md);
# on the CPU, with no launches to save, 1 (8 was 13% slower on the bandit).
ACCELERATOR_UNROLL = 8


def gradient_blocks(capacity: int, dim: int) -> int | None:
    """``grad_block`` of :func:`sample` for ``capacity`` rows and ``dim`` parameters (``None``: one sum)."""
    if capacity * dim <= WHOLE_SUM_WORK:
        return None
    return -(-capacity // GRADIENT_BLOCKS)


def epoch_unroll(backend: str | None = None) -> int:
    """``unroll`` of :func:`sample` on ``backend`` (``None``: the one that traces the program)."""
    return 1 if (backend or jax.default_backend()) == "cpu" else ACCELERATOR_UNROLL
