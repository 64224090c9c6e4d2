"""Variants of a sweep as one program: the grouping, the stacked carries and numbers, the group's chunk.

Variants whose configs agree once their traced numbers (settings with ``traced=True`` metadata) are set
aside run as one jitted program vmapped over (variant, seed); ``runner.run_group`` drives it, each
variant keeping its own fingerprint, checkpoints and results.
"""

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


def traced_fields(cfg: Any) -> tuple[str, ...]:
    """The settings (dotted paths) whose metadata says ``traced=True``: numbers that enter the episode
    only through traced arithmetic, so variants that differ in them alone can run as one program."""
    return settings.traced_paths(cfg)


def group_key(cfg: Any) -> str:
    """What variants of one program must share: the config less its traced numbers."""
    config = settings.leaves(settings.to_dict(cfg))
    for name in traced_fields(cfg):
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
    names = [n for n in traced_fields(first) if any(get(c, n) != get(first, n) for c in cfgs)]
    return {n: jnp.asarray([settings.traced_value(c, n) for c in cfgs], jnp.float32) for n in names}


def with_numbers(cfg: Any, numbers: dict[str, Any]) -> Any:
    """A copy of the frozen ``cfg`` with ``numbers`` (traced values) in place of those fields. The
    config's validation does not run again: the numbers were each validated in their own variant."""
    return settings.with_unchecked(cfg, numbers)


def group_chunk_function(exp: Experiment, cfg: Any, names: list[str], length: int):
    """``chunk(carry, numbers) -> (carry, metrics)`` for a group of variants: the carry has leading
    ``[variants, seeds]`` axes, ``numbers`` ``{field: [variants]}`` (``names``); every (variant, seed)
    runs ``exp.episode`` with ``cfg`` and its variant's numbers (not jitted); metrics come back as
    ``[variants, seeds, length, ...]``.

    The episodes run vmapped over one flat axis of seeds x variants (seed-major, so that a seed-sharded
    carry stays sharded in contiguous blocks), as a run of that many seeds of one variant would: the
    same program shape as :func:`runner.chunk_function`'s. On the CPU the Reacher's group compiled in 22-23 s
    this way against 26-34 s as a vmap of :func:`runner.chunk_function` over the variants (two batch axes),
    its chunk as fast (docs/performance.md, "Variants in one program").
    """

    def flat(x):  # [variants, seeds, ...] -> [seeds * variants, ...]
        x = jnp.swapaxes(x, 0, 1)
        return x.reshape(-1, *x.shape[2:])

    def unflat(x, variants):  # [seeds * variants, ...] -> [variants, seeds, ...]
        return jnp.swapaxes(x.reshape(-1, variants, *x.shape[1:]), 0, 1)

    def config_of(ni):  # cfg with one (variant, seed)'s traced numbers
        return with_numbers(cfg, dict(zip(names, ni, strict=True)))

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
