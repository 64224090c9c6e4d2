"""Fixed-capacity data buffers over one storage, a pytree whose leaves have a leading axis ``capacity``.

* :class:`Buffer`, append-only (the LaPSRL agents' "all data so far"): rows ``>= count`` are padding that
  consumers mask; rows that do not fit are dropped and counted in ``overflow``.
* :class:`Ring`, TD3's replay buffer: the write ``position`` wraps, overwriting the oldest row; ``sample``
  draws uniformly with replacement among the ``count`` valid rows (as Stable-Baselines3, CleanRL's).

:func:`uniform_indices` is the one uniform minibatch draw of replay sampling and SARAH-LD.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp


class Buffer(NamedTuple):
    data: Any  # pytree, leaves [capacity, ...]
    count: jax.Array  # int32 scalar, number of valid rows
    overflow: jax.Array  # int32 scalar, rows dropped because the buffer was full


def init(example_row: Any, capacity: int) -> Buffer:
    """An empty buffer for rows shaped like ``example_row``."""
    data = jax.tree.map(lambda x: jnp.zeros((capacity, *jnp.shape(x)), jnp.asarray(x).dtype), example_row)
    return Buffer(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def capacity(buf: Buffer) -> int:
    return jax.tree.leaves(buf.data)[0].shape[0]


def add(buf: Buffer, rows: Any, mask: jax.Array | None = None) -> Buffer:
    """Append the rows of ``rows`` (leaves ``[k, ...]``) where ``mask`` (bool ``[k]``, or ``None``) holds."""
    k = jax.tree.leaves(rows)[0].shape[0]
    mask = jnp.ones((k,), bool) if mask is None else mask
    cap = capacity(buf)
    pos = buf.count + jnp.cumsum(mask.astype(jnp.int32)) - 1
    keep = mask & (pos < cap)
    idx = jnp.where(keep, pos, cap)  # out of range -> dropped
    data = jax.tree.map(lambda d, r: d.at[idx].set(r.astype(d.dtype), mode="drop"), buf.data, rows)
    added = jnp.sum(keep.astype(jnp.int32))
    dropped = jnp.sum(mask.astype(jnp.int32)) - added
    return Buffer(data, buf.count + added, buf.overflow + dropped)


def valid_mask(buf: Buffer) -> jax.Array:
    """Bool ``[capacity]``: which rows hold data."""
    return jnp.arange(capacity(buf)) < buf.count


def uniform_indices(key: jax.Array, count: jax.Array | int, size: int) -> jax.Array:
    """``size`` indices uniform with replacement in ``[0, max(count, 1))``, int32 ``[size]`` (all 0, a padding
    row the caller must mask, when ``count == 0``)."""
    return jax.random.randint(key, (size,), 0, jnp.maximum(count, 1))


class Ring(NamedTuple):
    data: Any  # pytree, leaves [capacity, ...]
    count: jax.Array  # int32 scalar, valid rows: min(rows added, capacity)
    position: jax.Array  # int32 scalar, index of the next write (wraps to 0)


def ring_init(example_row: Any, capacity: int) -> Ring:
    """An empty ring buffer of ``capacity`` rows shaped like ``example_row`` (zeros)."""
    if int(capacity) < 1:
        raise ValueError(f"a ring buffer needs a positive capacity, got {capacity}")
    empty = init(example_row, int(capacity))
    return Ring(empty.data, empty.count, jnp.zeros((), jnp.int32))


def ring_add(buf: Ring, row: Any) -> Ring:
    """Write one row (leaves shaped like the example row) at ``position``, overwriting the oldest."""
    cap = capacity(buf)
    data = jax.tree.map(
        lambda d, r: jax.lax.dynamic_update_index_in_dim(d, jnp.asarray(r, d.dtype), buf.position, 0),
        buf.data,
        row,
    )
    return Ring(data, jnp.minimum(buf.count + 1, cap), (buf.position + 1) % cap)


def sample(key: jax.Array, buf: Ring, batch_size: int) -> Any:
    """``batch_size`` rows uniform with replacement among the valid ones (an empty buffer's zeros)."""
    idx = uniform_indices(key, buf.count, batch_size)
    return jax.tree.map(lambda d: jnp.take(d, idx, axis=0), buf.data)
