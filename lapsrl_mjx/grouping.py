"""Variants of a sweep as one program (``runner.run_group`` drives it): variants whose configs agree but for
their traced numbers (``traced=True`` settings) run vmapped over (variant, seed)."""

from __future__ import annotations

import json
from typing import Any

import jax
import jax.numpy as jnp
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from lapsrl_mjx import settings
from lapsrl_mjx.experiments.base import Experiment
from lapsrl_mjx.mesh import SEED_AXIS


def stack_carries(carries: list, mesh: Mesh):
    """The variants' carries ``[seeds, ...]`` stacked on a leading variant axis, ``[variants, seeds, ...]``
    (the seed axis sharded as before), and that sharding."""
    sharding = NamedSharding(mesh, PartitionSpec(None, SEED_AXIS))
    stack = jax.jit(lambda cs: jax.tree.map(lambda *x: jnp.stack(x), *cs), out_shardings=sharding)
    return stack(carries), sharding


def group_key(cfg: Any) -> str:
    """What variants of one program must share: the config less its traced numbers."""
    config = settings.leaves(settings.to_dict(cfg))
    for name in settings.traced_paths(cfg):
        if settings.traced_value(cfg, name) is not None:
            del config[name]
    return json.dumps(config, sort_keys=True, default=str)


def groups(cfgs: dict[str, Any]) -> list[list[str]]:
    """The variants of a sweep in groups that can run as one program (each in file order)."""
    out: dict[str, list[str]] = {}
    for name, cfg in cfgs.items():
        out.setdefault(group_key(cfg), []).append(name)
    return list(out.values())


def traced_numbers(cfgs: list[Any]) -> dict[str, jax.Array]:
    """``{field: [variants]}``: the traced fields in which the variants of a group differ, stacked (a
    field's word as NaN, :func:`settings.traced_value`)."""
    first = cfgs[0]
    get = settings.get
    names = [n for n in settings.traced_paths(first) if any(get(c, n) != get(first, n) for c in cfgs)]
    return {n: jnp.asarray([settings.traced_value(c, n) for c in cfgs], jnp.float32) for n in names}


def group_chunk_function(exp: Experiment, cfg: Any, names: list[str], length: int):
    """``chunk(carry, numbers) -> (carry, metrics)`` for a group of variants (not jitted): the carry has
    leading ``[variants, seeds]`` axes, ``numbers`` is ``{field: [variants]}`` (``names``), metrics come back
    as ``[variants, seeds, length, ...]``. The episodes run vmapped over one flat seed-major axis of
    seeds x variants (a seed-sharded carry stays in contiguous blocks), the program shape of one variant's
    chunk (:func:`runner.chunk_function`), which compiles faster than a vmap over the variants."""

    def flat(x):  # [variants, seeds, ...] -> [seeds * variants, ...]
        x = jnp.swapaxes(x, 0, 1)
        return x.reshape(-1, *x.shape[2:])

    def unflat(x, variants):  # [seeds * variants, ...] -> [variants, seeds, ...]
        return jnp.swapaxes(x.reshape(-1, variants, *x.shape[1:]), 0, 1)

    def config_of(ni):  # cfg with one (variant, seed)'s traced numbers, each validated in its own variant
        return settings.with_unchecked(cfg, dict(zip(names, ni, strict=True)))

    def chunk(carry, numbers):
        variants, seeds = jax.tree.leaves(carry)[0].shape[:2]
        nums = [jnp.tile(jnp.asarray(numbers[n]), seeds) for n in names]  # seed-major, as flat()
        if exp.independent_episodes is not None:  # the chunk's episodes at once (Experiment)
            episodes = jax.vmap(lambda ci, ni: exp.independent_episodes(ci, config_of(ni), length))
            out, metrics = episodes(jax.tree.map(flat, carry), nums)
            return jax.tree.map(lambda x: unflat(x, variants), (out, metrics))

        def one_episode(c, _):
            return jax.vmap(lambda ci, ni: exp.episode(ci, config_of(ni)))(c, nums)

        out, metrics = jax.lax.scan(one_episode, jax.tree.map(flat, carry), None, length=length)
        metrics = jax.tree.map(lambda m: unflat(jnp.swapaxes(m, 0, 1), variants), metrics)
        return jax.tree.map(lambda x: unflat(x, variants), out), metrics

    return chunk
