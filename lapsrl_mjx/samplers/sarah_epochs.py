"""SARAH-LD's chain as loops: epochs (a full-gradient step, then minibatch steps) until the step count.

:func:`run` takes a :class:`sarah_state.Kernel`'s pieces and runs them as XLA while loops: the epoch's
minibatch steps ``unroll`` at a time while that many remain (fewer loop iterations: on a GPU each copies
its predicate to the host), then one at a time; or, with ``inner``, as one call per epoch (a
benchmark's Pallas kernel, ``benchmarks/kernels/pallas_sarah.inner``). ``sarah_ld.sample`` calls it.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from lapsrl_mjx.samplers.sampler_settings import STEP
from lapsrl_mjx.samplers.sarah_state import Context, Kernel, State


def run(
    kernel: Kernel,
    key,
    state: State,
    ctx: Context,
    total,
    unroll: int = 1,
    inner: Callable | None = None,
    draws: str = STEP,
) -> State:
    """Epochs (a full-gradient step, then minibatch steps up to the epoch's end) until ``total``.

    ``unroll`` minibatch steps run per iteration of the epoch's loop while at least that many remain,
    then the rest one per iteration: the same steps in the same order, fewer loop iterations (on a GPU
    each iteration copies its predicate to the host). ``draws`` (:data:`DRAWS`) says whether an unrolled
    iteration draws its steps' minibatch rows and noise step by step or all at once before them.
    ``inner(key, state, ctx, end)``, if given, takes an epoch's minibatch steps in its place.
    """

    def one(s, rows=None, eps=None):
        return kernel.move(key, s, kernel.minibatch_gradient(key, s, ctx, rows), ctx, eps)

    def one_step(carry):
        end, s = carry
        return end, one(s)

    def unrolled_steps(carry):
        end, s = carry
        if draws == STEP:
            return end, jax.lax.fori_loop(0, unroll, lambda _, t: one(t), s, unroll=True)
        steps = s.step + jnp.arange(unroll, dtype=s.step.dtype)
        rows = jax.vmap(lambda k: kernel.minibatch(key, k, ctx))(steps)  # leaves [unroll, b_cap, ...]
        eps = jax.vmap(lambda k: kernel.noise(key, k, ctx))(steps)
        for j in range(unroll):  # the unroll itself: one step per block entry, in order
            s = one(s, jax.tree.map(lambda r, j=j: r[j], rows), eps[j])
        return end, s

    def epoch(s):
        s = kernel.move(key, s, kernel.full_gradient(s, ctx), ctx)
        end = jnp.minimum(s.step - 1 + ctx.m, total)
        if inner is not None:
            return inner(key, s, ctx, end)
        carry = (end, s)
        if unroll > 1:
            carry = jax.lax.while_loop(lambda c: c[0] - c[1].step >= unroll, unrolled_steps, carry)
        _, s = jax.lax.while_loop(lambda c: c[1].step < c[0], one_step, carry)
        return s

    return jax.lax.while_loop(lambda s: s.step < total, epoch, state)
