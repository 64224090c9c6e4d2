"""Seeds on devices: the 1-d mesh ``"seed"`` over all (hosts') devices, the seeds' keys
``fold_in(key(base_seed), i)`` (whatever the seed count and padding), and fetching sharded results."""

from __future__ import annotations

import math
import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding

SEED_AXIS = "seed"


def maybe_initialize_distributed() -> bool:
    """Call ``jax.distributed.initialize()`` for a multi-host launch (docs/multihost.md): one set by
    ``JAX_COORDINATOR_ADDRESS`` (with ``JAX_NUM_PROCESSES``, ``JAX_PROCESS_ID``), or one that jax detects
    (SLURM, Open MPI, Cloud TPU) where ``LAPSRL_DISTRIBUTED=1``. Returns whether it initialised."""
    if os.environ.get("JAX_COORDINATOR_ADDRESS"):
        jax.distributed.initialize(
            coordinator_address=os.environ["JAX_COORDINATOR_ADDRESS"],
            num_processes=int(os.environ["JAX_NUM_PROCESSES"]),
            process_id=int(os.environ["JAX_PROCESS_ID"]),
        )
        return True
    if os.environ.get("LAPSRL_DISTRIBUTED") == "1":
        jax.distributed.initialize()
        return True
    return False


def seed_mesh(devices=None) -> Mesh:
    """A 1-d mesh over all devices (all hosts' devices in a multi-host run) named ``"seed"``."""
    devices = jax.devices() if devices is None else devices
    return Mesh(np.asarray(devices), (SEED_AXIS,))


def padded_seed_count(seeds: int, num_devices: int) -> int:
    return int(math.ceil(seeds / num_devices) * num_devices)


def seed_keys(base_seed: int, count: int) -> jax.Array:
    """Typed keys ``fold_in(key(base_seed), i)`` for ``i < count``: seed ``i`` never depends on ``count``."""
    base = jax.random.key(base_seed)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(count, dtype=jnp.uint32))


def seed_indices(count: int, sharding: NamedSharding, start: int = 0) -> jax.Array:
    """``arange(start, start + count)`` as a global array laid out by ``sharding`` (across processes too)."""
    host = np.arange(start, start + count, dtype=np.uint32)
    return jax.make_array_from_callback((count,), sharding, lambda idx: host[idx])


def to_host(tree: Any) -> Any:
    """Fetch a (possibly multi-process) sharded pytree to numpy on every process."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return jax.tree.map(np.asarray, multihost_utils.process_allgather(tree, tiled=True))
    return jax.tree.map(np.asarray, tree)
