"""Fixed-capacity data buffer with a count of valid rows (fixed shapes; masked sums downstream).

The buffer holds a pytree whose leaves have a leading axis of length ``capacity``. Rows at index
``>= count`` are padding: every consumer masks them (``valid_mask``). Appending never changes
shapes; rows that do not fit are dropped and ``overflow`` counts them.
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
    """Append the rows of ``rows`` (leaves ``[k, ...]``) whose ``mask`` is true, in order.

    Args:
        buf: the buffer.
        rows: pytree with leaves ``[k, ...]``.
        mask: bool ``[k]``; all rows when ``None``.
    """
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
