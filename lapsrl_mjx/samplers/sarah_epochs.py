"""SARAH-LD's chain as XLA while loops (``sarah_ld.sample`` calls :func:`run`): epochs of a full-gradient
step, then minibatch steps, until the step count."""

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
    """Epochs (a full-gradient step, then minibatch steps up to the epoch's end) until ``total`` steps.

    ``unroll`` minibatch steps run per loop iteration while that many remain, then one per iteration: the
    same steps, fewer iterations (on a GPU each copies its predicate to the host). ``draws``
    (:data:`DRAWS`): an unrolled iteration draws its rows and noise step by step or all at once first.
    ``inner(key, state, ctx, end)``, if given, takes an epoch's minibatch steps instead.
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
