"""Each episode's reset key, shared by every experiment on one environment.

Episode ``e`` of the seed whose runner key is ``seed_key`` starts from ``env.reset(reset_key(seed_key, e))``,
whatever the experiment and however many episodes it runs, so an oracle and every agent of one base seed
meet the same initial states (the same-state regret pairs them). Everything else a seed draws comes from
``carried_key(seed_key)``, a stream independent of the resets.
"""

from __future__ import annotations

import jax

RESET_STREAM = 0x5E7  # fold_in tag of the reset-key stream (other streams split the carried key)
OTHER_STREAM = 0


def reset_key(seed_key: jax.Array, episode: jax.Array | int) -> jax.Array:
    """The key of ``env.reset`` in episode ``episode`` (0-based) of the seed keyed ``seed_key``."""
    return jax.random.fold_in(jax.random.fold_in(seed_key, RESET_STREAM), episode)


def carried_key(seed_key: jax.Array) -> jax.Array:
    """The root of a seed's other randomness (planner, sampler), independent of the reset stream."""
    return jax.random.fold_in(seed_key, OTHER_STREAM)
