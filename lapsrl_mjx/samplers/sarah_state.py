"""SARAH-LD's records (``sarah_ld.py`` has the algorithm): the chain's :class:`State`, the per-call
:class:`Context`, the :class:`Kernel` ``build_kernel`` returns and the :class:`Info` of ``sample``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax


class Info(NamedTuple):
    """What one call of ``sarah_ld.sample`` did."""

    grad_evals: jax.Array  # int32, per-datum gradients (the complexity): n per full, 2B per inner step
    num_steps: jax.Array  # Langevin steps taken, min(requested, max_steps)
    requested_steps: jax.Array  # before the cap
    capped: jax.Array  # whether max_steps bound


class State(NamedTuple):
    """The chain's state (flat parameter vectors ``[d]``)."""

    position: jax.Array  # theta_k
    previous: jax.Array  # theta_{k-1}, the minibatch difference's second point
    v: jax.Array  # SARAH's gradient estimate of the last step
    step: jax.Array  # int32 k, steps taken


class Context(NamedTuple):
    """Per-call traced quantities shared by every step of a chain (see :meth:`Kernel.context`)."""

    data: Any  # pytree, leaves [capacity, ...]
    n: jax.Array  # int32, valid rows
    gamma: jax.Array  # max(n, 1), the temperature
    eta: jax.Array  # step size
    noise_scale: jax.Array  # sqrt(2 eta / gamma)
    b: jax.Array  # int32, minibatch size
    m: jax.Array  # int32, epoch length
    batch_w: jax.Array  # [b_cap], 1/B on the first B entries (0 without data)


class Kernel(NamedTuple):
    """SARAH-LD for one model (from :func:`build_kernel`). All functions are pure and jittable.

    Attributes:
        context: ``context(data, num_data, step_size, epoch_length=None) -> Context``.
        full_gradient: ``full_gradient(state, ctx) -> [d]``, ``grad F`` at ``state.position``.
        minibatch_gradient: ``minibatch_gradient(key, state, ctx, rows=None) -> [d]``, SARAH's recursive
            estimate, on the step's minibatch ``rows`` (``None``: drawn here, as ``minibatch(...)``).
        move: ``move(key, state, v, ctx, eps=None) -> State``, the Langevin update with gradient estimate
            ``v`` and the step's standard normal noise ``eps`` (``None``: drawn here, as ``noise(...)``).
        step: ``step(key, state, ctx) -> State``, one step (full gradient at an epoch start).
        position: ``position(state)``, the iterate as a parameter pytree.
        minibatch: ``minibatch(key, step, ctx) -> rows``, the minibatch rows of step ``step`` (leaves
            ``[b_cap, ...]``), drawn from ``fold_in(key, 2 step + 1)``.
        noise: ``noise(key, step, ctx) -> [d]``, the standard normal noise of step ``step``.
    """

    context: Callable
    full_gradient: Callable
    minibatch_gradient: Callable
    move: Callable
    step: Callable
    position: Callable
    minibatch: Callable
    noise: Callable
