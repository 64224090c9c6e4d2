"""SARAH-LD: variance-reduced stochastic gradient Langevin dynamics (paper Algorithm 4).

Kinoshita & Suzuki (2022), in the paper's Bayesian notation. The target is the posterior
``nu(theta) ∝ exp(-n F(theta))`` with ``F = (1/n) sum_i f_i`` and
``f_i(theta) = -log p(x_i | theta) - log pi(theta) / n``. One epoch of length ``m``:

    v        = grad F(theta^(s))                                 (full gradient, n per-datum grads)
    theta   <- theta - eta v + sqrt(2 eta / n) eps
    repeat m - 1 times, with a fresh minibatch I of size B:
        v      <- (1/B) sum_{i in I} [grad f_i(theta_k) - grad f_i(theta_{k-1})] + v   (2B grads)
        theta  <- theta - eta v + sqrt(2 eta / n) eps

As in BlackJAX: :func:`init` makes a ``State``, :func:`build_kernel` a ``Kernel`` whose ``step(key, state,
ctx)`` takes one step (records in ``sarah_state.py``), and :func:`sample` runs a whole chain with the same
pieces (epoch loops in ``sarah_epochs.py``). Step ``k`` draws its noise from ``fold_in(key, 2k)`` and its
minibatch from ``fold_in(key, 2k + 1)``.

Fixed shapes: the data live in a buffer of static capacity with ``n`` valid rows, full gradients are masked
sums, the minibatch has a static cap ``ceil(sqrt(capacity))`` with its first ``B = min(ceil(sqrt(n)), cap)``
entries weighted, its indices uniform *with* replacement among the ``n`` rows (unbiased, O(B) under a traced
``n``). The step count is traced (Algorithm 3) and capped by the static ``max_steps``. With ``n = 0`` the
chain targets the prior (``gamma = max(n, 1)``). Under ``jax.vmap`` chains of different ``m`` run in
lock-step (each epoch as long as the longest).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from lapsrl_mjx.data import buffer
from lapsrl_mjx.samplers import sarah_epochs
from lapsrl_mjx.samplers.sampler_settings import DRAWS, STEP
from lapsrl_mjx.samplers.sarah_state import Context, Info, Kernel, State


def _ceil_sqrt(n: jax.Array) -> jax.Array:
    r = jnp.ceil(jnp.sqrt(n.astype(jnp.float32))).astype(jnp.int32)
    # guard against float rounding: smallest r with r*r >= n
    r = jnp.where((r - 1) * (r - 1) >= n, r - 1, r)
    r = jnp.where(r * r < n, r + 1, r)
    return jnp.maximum(r, 1)


def init(position: Any) -> State:
    """A fresh chain at ``position`` (a parameter pytree): its first step is a full-gradient step."""
    flat, _ = ravel_pytree(position)
    return State(flat, flat, jnp.zeros_like(flat), jnp.zeros((), jnp.int32))


_new_state = init  # ``sample``'s argument ``init`` shadows the name


def build_kernel(
    log_likelihood: Callable[[Any, Any], jax.Array],
    log_prior: Callable[[Any], jax.Array],
    like: Any,
    *,
    grad_block: int | None = None,
    loglik_grad: Callable | None = None,
    loglik_grad_difference: Callable | None = None,
    noise: Callable | None = None,
) -> Kernel:
    """SARAH-LD's kernel for a model.

    Args:
        log_likelihood: ``log_likelihood(theta, x) -> scalar`` for ONE datum ``x`` (a row of the data).
        log_prior: ``log_prior(theta) -> scalar``.
        like: a parameter pytree of the right structure (its values are not used).
        grad_block: static block length of full gradients: a ``fori_loop`` over the ``ceil(n / grad_block)``
            blocks holding data (same value to float32 rounding); ``None``: one masked sum.
        loglik_grad: ``fn(flats [P, d], rows, weights [R]) -> [P, d]``, the gradient of
            ``sum_r weights_r log_likelihood(theta_p, rows_r)`` at ``P`` points (``models/mlp_grad.py``),
            for full gradients; ``None``: ``jax.grad``.
        loglik_grad_difference: ``fn(flats [2, d], rows, weights [R]) -> [d]``, the first point's gradient
            minus the second's, for the minibatch difference; ``None``: two gradients.
        noise: ``noise(key, step, shape, dtype)``, step ``step``'s Gaussian noise (a benchmark's);
            ``None``: ``jax.random.normal`` of ``fold_in(key, 2 step)``.

    Returns:
        A :class:`Kernel`.
    """
    flat_like, unravel = ravel_pytree(like)
    dtype = flat_like.dtype

    def loglik_sum(flat, rows, weights):
        theta = unravel(flat)
        ll = jax.vmap(lambda x: log_likelihood(theta, x))(rows)
        return jnp.sum(weights * ll)

    if loglik_grad is None:
        grad_loglik_sum = jax.grad(loglik_sum)
    else:

        def grad_loglik_sum(flat, rows, weights):
            return loglik_grad(flat[None], rows, weights)[0]

    grad_log_prior = jax.grad(lambda flat: log_prior(unravel(flat)))

    def context(data, num_data, step_size, epoch_length=None) -> Context:
        capacity = jax.tree.leaves(data)[0].shape[0]
        n = jnp.asarray(num_data, jnp.int32)
        gamma = jnp.maximum(n, 1).astype(dtype)
        eta = jnp.asarray(step_size, dtype)
        b_cap = max(1, math.isqrt(max(capacity - 1, 0)) + 1)  # ceil(sqrt(capacity)): the static cap
        b = jnp.minimum(_ceil_sqrt(n), b_cap)
        if epoch_length is None:
            m = _ceil_sqrt(n)
        else:
            m = jnp.maximum(jnp.asarray(epoch_length, jnp.int32), 1)
        has_data = (n > 0).astype(dtype)
        batch_w = (jnp.arange(b_cap) < b).astype(dtype) / b.astype(dtype) * has_data
        return Context(data, n, gamma, eta, jnp.sqrt(2.0 * eta / gamma), b, m, batch_w)

    def masked_loglik_grad(flat, ctx):  # sum_{i < n} grad log p(x_i | theta)
        capacity = jax.tree.leaves(ctx.data)[0].shape[0]
        if grad_block is None or grad_block >= capacity:
            valid = (jnp.arange(capacity) < ctx.n).astype(flat.dtype)
            return grad_loglik_sum(flat, ctx.data, valid)
        size = int(grad_block)
        blocks = -(-capacity // size)

        def pad(d):  # [capacity, ...] -> [blocks, size, ...] (padding rows are masked)
            d = jnp.pad(d, [(0, blocks * size - capacity)] + [(0, 0)] * (d.ndim - 1))
            return d.reshape(blocks, size, *d.shape[1:])

        blocked = jax.tree.map(pad, ctx.data)

        def body(j, g):
            rows = jax.tree.map(lambda d: jax.lax.dynamic_index_in_dim(d, j, keepdims=False), blocked)
            w = (j * size + jnp.arange(size) < ctx.n).astype(flat.dtype)
            return g + grad_loglik_sum(flat, rows, w)

        used = (ctx.n + size - 1) // size
        return jax.lax.fori_loop(0, used, body, jnp.zeros_like(flat))

    def full_gradient(state: State, ctx: Context) -> jax.Array:
        # grad F = -(sum_i grad log p(x_i) + grad log pi) / n
        flat = state.position
        return -(masked_loglik_grad(flat, ctx) + grad_log_prior(flat)) / ctx.gamma

    def minibatch(key, step, ctx: Context):
        idx = buffer.uniform_indices(jax.random.fold_in(key, 2 * step + 1), ctx.n, ctx.batch_w.shape[0])
        return jax.tree.map(lambda d: d[idx], ctx.data)

    def step_noise(key, step, ctx: Context) -> jax.Array:
        if noise is None:
            return jax.random.normal(jax.random.fold_in(key, 2 * step), flat_like.shape, dtype)
        return noise(key, step, flat_like.shape, dtype)

    def minibatch_gradient(key, state: State, ctx: Context, rows=None) -> jax.Array:
        # (1/B) sum_I [grad f_i(new) - grad f_i(old)] + v
        if rows is None:
            rows = minibatch(key, state.step, ctx)
        new, old = state.position, state.previous
        if loglik_grad_difference is not None:
            g = loglik_grad_difference(jnp.stack([new, old]), rows, ctx.batch_w)
            g_prior = (grad_log_prior(new) - grad_log_prior(old)) / ctx.gamma
            return -(g + g_prior) + state.v
        g_new = grad_loglik_sum(new, rows, ctx.batch_w) + grad_log_prior(new) / ctx.gamma
        g_old = grad_loglik_sum(old, rows, ctx.batch_w) + grad_log_prior(old) / ctx.gamma
        return -(g_new - g_old) + state.v

    def move(key, state: State, v: jax.Array, ctx: Context, eps=None) -> State:
        flat = state.position
        if eps is None:
            eps = step_noise(key, state.step, ctx)
        new = flat - ctx.eta * v + ctx.noise_scale * eps
        return State(new, flat, v, state.step + 1)

    def step(key, state: State, ctx: Context) -> State:
        start = state.step % ctx.m == 0
        v = jax.lax.cond(
            start,
            lambda: full_gradient(state, ctx),
            lambda: minibatch_gradient(key, state, ctx),
        )
        return move(key, state, v, ctx)

    def position(state: State) -> Any:
        return unravel(state.position)

    return Kernel(context, full_gradient, minibatch_gradient, move, step, position, minibatch, step_noise)


def sample(
    key: jax.Array,
    log_likelihood: Callable[[Any, Any], jax.Array],
    log_prior: Callable[[Any], jax.Array],
    data: Any,
    num_data: jax.Array,
    init: Any,
    *,
    step_size: jax.Array | float,
    num_steps: jax.Array | int,
    max_steps: int = 100_000,
    epoch_length: jax.Array | int | None = None,
    grad_block: int | None = None,
    loglik_grad: Callable | None = None,
    loglik_grad_difference: Callable | None = None,
    noise: Callable | None = None,
    inner: Callable | None = None,
    unroll: int = 1,
    draws: str = STEP,
) -> tuple[Any, Info]:
    """Run SARAH-LD from ``init`` and return the last iterate as the posterior sample.

    Args:
        key: PRNG key (typed or raw); used once, never stored.
        log_likelihood: ``log_likelihood(theta, x) -> scalar`` for ONE datum ``x`` (a row of ``data``);
            prefer ``theta @ one_hot(i)`` to ``theta[i]`` (a scatter-add gradient, slow vmapped on a GPU).
        log_prior: ``log_prior(theta) -> scalar`` log prior density.
        data: pytree whose leaves have leading axis ``capacity``; rows ``>= num_data`` are padding.
        num_data: int scalar (traced), ``n``, the number of valid rows.
        init: initial sample ``rho_0`` (a parameter pytree; chained or from the prior).
        step_size: ``eta`` (traced scalar).
        num_steps: ``K`` (traced scalar; rounded down, clipped to ``[0, max_steps]``).
        max_steps: static cap on the number of steps.
        epoch_length: epoch length ``m``; default ``ceil(sqrt(n))``.
        grad_block, loglik_grad, loglik_grad_difference, noise: see :func:`build_kernel`.
        inner: ``inner(key, state, ctx, end) -> State``, an epoch's minibatch steps up to step ``end`` in
            place of the XLA loop (a benchmark's Pallas kernel, ``benchmarks/kernels/pallas_sarah.py``).
        unroll: static minibatch steps per iteration of the epoch's loop (the same chain to rounding).
        draws: static, :data:`DRAWS` (``SamplerSettings.draws``).

    Returns:
        ``(theta, info)``: the sample (same structure as ``init``) and an :class:`Info`.
    """
    if not isinstance(unroll, int) or isinstance(unroll, bool) or unroll < 1:
        raise ValueError(f"unroll must be an integer >= 1, got {unroll!r}")
    if draws not in DRAWS:
        raise ValueError(f"draws must be one of {DRAWS}, got {draws!r}")
    kernel = build_kernel(
        log_likelihood,
        log_prior,
        init,
        grad_block=grad_block,
        loglik_grad=loglik_grad,
        loglik_grad_difference=loglik_grad_difference,
        noise=noise,
    )
    state = _new_state(init)
    ctx = kernel.context(data, num_data, step_size, epoch_length)
    requested = jnp.floor(jnp.maximum(jnp.asarray(num_steps, jnp.float32), 0.0))
    capped = requested > max_steps
    total = jnp.minimum(requested, float(max_steps)).astype(jnp.int32)

    state = sarah_epochs.run(kernel, key, state, ctx, total, unroll, inner, draws)

    n, m, b = ctx.n, ctx.m, ctx.b
    epochs = (total + m - 1) // m
    inner_steps = total - epochs
    grad_evals = epochs * n + 2 * inner_steps * b * (n > 0)
    info = Info(grad_evals, total, requested.astype(jnp.float32), capped)
    return kernel.position(state), info
