"""The runner: seeds as a vmap axis sharded over devices, episodes scanned in chunks, orbax checkpoints.

For one variant of a sweep::

    keys   = [fold_in(key(seed), i) for i in range(seeds)]      # seed i has the same key whatever --seeds
    carry  = vmap(init)(keys)                                    # sharded over a mesh axis "seed"
    repeat:  carry, metrics = jit(scan(vmap(episode), length=chunk))(carry)
             save {carry, metrics so far, meta} with orbax under checkpoints/<sweep>/<variant>/

Resuming restores the newest finalised checkpoint and calls the same chunk function, so the result is
bit-identical to an uninterrupted run; a checkpoint of another fingerprint (:func:`fingerprint`) is refused.
The seed axis is padded to a multiple of the device count (padded seeds are dropped from the results).
Seed i's key, initial state and first prior draw do not depend on the seed count, but its floats may (XLA
compiles each batch size on its own); a run repeated with the same seed count is bit-identical.
Compiled chunk programs are kept per process (:mod:`lapsrl_mjx.programs`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from lapsrl_mjx import programs, results, settings
from lapsrl_mjx.checkpointing import CheckpointMismatch, Checkpoints  # noqa: F401 -- what run_* raise
from lapsrl_mjx.experiments.base import Experiment
from lapsrl_mjx.grouping import group_chunk_function, groups, stack_carries, traced_numbers
from lapsrl_mjx.mesh import SEED_AXIS, padded_seed_count, seed_indices, seed_mesh, to_host


@dataclasses.dataclass
class VariantResult:
    metrics: dict[str, np.ndarray]  # [seeds, episodes, ...]
    wall_time_s: float  # of this run (after a resume: the resumed part only), compile included
    compile_time_s: float
    chunk_times_s: list[float]  # every chunk's, those before a resume read from the checkpoint
    resumed_from: int  # episodes already done when the run started
    group: tuple[str, ...] = ()  # the variants whose chunks ran as one program with it (none: alone)
    # every call that ran chunks of it, this one last: episodes from-to, machine, wall and compile time
    calls: list[dict] = dataclasses.field(default_factory=list)


# Raised whenever what a checkpointed carry means changes, so an older checkpoint is refused by its number.
FINGERPRINT_SCHEMA = 4


def fingerprint(
    exp: Experiment, cfg: Any, seeds: int, base_seed: int, padded: int, seed_start: int = 0
) -> dict:
    """What a checkpoint must match to resume: the schema, experiment, whole config, seeds (a slice's
    start too), base seed and padded seed count, and their hash."""
    body = {
        "schema": FINGERPRINT_SCHEMA,
        "experiment": exp.name,
        "config": settings.to_dict(cfg),
        "seeds": seeds,
        "seed": base_seed,
        "padded": padded,
        "seed_start": seed_start,
    }
    body["hash"] = hashlib.sha256(json.dumps(body, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return body


def init_function(exp: Experiment, cfg: Any):
    """``init(keys) -> carry``: every seed's initial carry, ``keys`` ``[seeds]`` (not jitted)."""
    return jax.vmap(lambda k: exp.init(k, cfg))


def chunk_function(exp: Experiment, cfg: Any, length: int):
    """``chunk(carry) -> (carry, metrics)``: ``length`` episodes of every seed (not jitted); the carry has a
    leading seed axis, metrics come back as ``[seeds, length, ...]``."""
    if exp.independent_episodes is not None:
        return jax.vmap(lambda c: exp.independent_episodes(c, cfg, length))

    def one_episode(carry, _):
        return jax.vmap(lambda c: exp.episode(c, cfg))(carry)

    def chunk(carry):
        carry, metrics = jax.lax.scan(one_episode, carry, None, length=length)
        return carry, jax.tree.map(lambda m: jnp.swapaxes(m, 0, 1), metrics)  # [seeds, length, ...]

    return chunk


def run_variant(exp: Experiment, cfg: Any, *, ckpt_dir: Path | None, progress=None, **kw) -> VariantResult:
    """:func:`run_group` of one variant; ``ckpt_dir`` its checkpoint folder (``None``: none), ``progress``
    ``progress(episodes_done, episodes_total)`` or ``None``, ``kw`` the rest of :func:`run_group`'s."""
    prog = None if progress is None else (lambda _, done, total: progress(done, total))
    return run_group(exp, {"": cfg}, ckpt_dirs={"": ckpt_dir}, progress=prog, **kw)[""]


def run_group(
    exp: Experiment,
    cfgs: dict[str, Any],
    *,
    seeds: int,
    base_seed: int,
    episodes: int,
    chunk: int,
    ckpt_dirs: dict[str, Path | None],
    resume: bool = False,
    progress=None,
    stop_after_chunks: int | None = None,
    deadline: float | None = None,
    devices=None,
    seed_start: int = 0,
) -> dict[str, VariantResult]:
    """Run variants that differ only in traced numbers (one :func:`groups` entry, or one variant) as one
    program. Each keeps its own fingerprint, checkpoints and results (its floats equal a separate run's to
    float32 rounding); finished ones are restored, the others run together when their checkpoints stand at
    the same episode, else one after another.

    Args:
        cfgs: ``{variant: config}``, in order (each config's ``episodes`` field equal to ``episodes``).
        chunk: episodes per compiled call and per checkpoint.
        ckpt_dirs: ``{variant: checkpoint folder, or None for no checkpoints}``.
        resume: continue from the newest checkpoint (if any; error if it does not match).
        progress: ``progress(variant, episodes_done, episodes_total)`` after each chunk, or ``None``.
        stop_after_chunks: stop (as if interrupted) after this many chunks; for tests.
        deadline: a ``time.perf_counter()`` value: stop after the first chunk that ends past it.
        devices: devices for the seed mesh (default: all).
        seed_start: run seeds ``seed_start .. seed_start + seeds - 1`` (a slice, :mod:`lapsrl_mjx.slices`).

    Returns:
        ``{variant: VariantResult}``; the grouped ones name the group in ``group``.
    """
    t_start = time.perf_counter()
    runs = {
        n: _prepare(exp, c, seeds, base_seed, ckpt_dirs[n], resume, devices, seed_start)
        for n, c in cfgs.items()
    }
    todo = [n for n in cfgs if runs[n].done < episodes]
    batches = [todo] if len({runs[n].done for n in todo}) == 1 else [[n] for n in todo]
    batches += [[n] for n in cfgs if n not in todo]  # finished: nothing runs, the results are read back
    out = {}
    for names in batches:
        prog = [None if progress is None else (lambda d, t, n=n: progress(n, d, t)) for n in names]
        res = _advance(
            exp,
            [cfgs[n] for n in names],
            [runs[n] for n in names],
            episodes,
            chunk,
            t_start,
            prog,
            stop_after_chunks,
            deadline,
            names,
        )
        out.update(zip(names, res, strict=True))
    return {n: out[n] for n in cfgs}


@dataclasses.dataclass
class _Run:
    """One variant's state in the runner's loop: its checkpoints, carry and metrics so far."""

    fp: dict
    sharding: NamedSharding
    ckpt: Checkpoints | None
    carry: Any
    done: int
    metrics_parts: list
    chunk_times: list[float]
    seeds: int
    calls: list[dict]  # the earlier calls', read from the checkpoint (see VariantResult.calls)


def _prepare(exp, cfg, seeds, base_seed, ckpt_dir, resume, devices, seed_start) -> _Run:
    """The seed mesh, fingerprint and initial carry of a variant, or its newest good checkpoint."""
    mesh = seed_mesh(devices)
    ndev = mesh.devices.size
    padded = padded_seed_count(seeds, ndev)
    sharding = NamedSharding(mesh, PartitionSpec(SEED_AXIS))
    fp = fingerprint(exp, cfg, seeds, base_seed, padded, seed_start)

    indices = seed_indices(padded, sharding, seed_start)

    def init_one(i):
        return exp.init(jax.random.fold_in(jax.random.key(base_seed), i), cfg)

    init = jax.jit(jax.vmap(init_one), out_shardings=sharding)
    abstract = jax.eval_shape(init, indices)
    abstract = jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=sharding), abstract)

    ckpt = Checkpoints(ckpt_dir) if ckpt_dir is not None else None
    done, metrics_parts, carry = 0, [], None
    chunk_times: list[float] = []  # every chunk's: those restored from the checkpoint, then this run's
    calls: list[dict] = []
    if ckpt is not None:
        latest = ckpt.latest()
        if latest is not None:
            ckpt.check_resumable(latest, fp, FINGERPRINT_SCHEMA, resume)
            # the newest step that reads back whole (unreadable newer ones: one warning line)
            good = ckpt.restore_newest_good(abstract, fp["hash"])
            if good is not None:
                step, carry, metrics, saved_meta = good
                metrics_parts, done = [metrics], step
                chunk_times = [float(t) for t in saved_meta.get("chunk_times_s", [])]
                calls = list(saved_meta.get("calls", []))
    if carry is None:
        carry = init(indices)
    return _Run(fp, sharding, ckpt, carry, done, metrics_parts, chunk_times, seeds, calls)


def _advance(exp, cfgs, runs, episodes, chunk, t_start, progress, stop_after_chunks, deadline, names=()):
    """Run chunks until every run has ``episodes`` (or a stop): one run alone, or several (their
    ``done`` equal) as one program vmapped over the variants (:func:`group_chunk_function`)."""
    grouped = len(runs) > 1
    if grouped:
        numbers = traced_numbers(cfgs)
        carry, sharding = stack_carries([r.carry for r in runs], runs[0].sharding.mesh)
        split = jax.jit(
            lambda c: [jax.tree.map(lambda x, v=v: x[v], c) for v in range(len(runs))],
            out_shardings=[r.sharding for r in runs],
        )
    else:
        sharding, carry = runs[0].sharding, runs[0].carry
    done, resumed_from = runs[0].done, runs[0].done
    machine = results.device_info()

    def this_call():  # this call's entry in every run's list of calls, up to the chunks run so far
        wall = time.perf_counter() - t_start
        return {
            "from": resumed_from,
            "to": done,
            "device": machine,
            "wall_time_s": wall,
            "compile_time_s": compile_time,
        }

    compiled: dict[int, Any] = {}
    compile_time = 0.0
    chunks_run = 0
    while done < episodes:
        length = min(chunk, episodes - done)
        if length not in compiled:
            t0 = time.perf_counter()
            config = json.dumps(settings.to_dict(cfgs[0]), sort_keys=True, default=str)
            if grouped:
                fn = group_chunk_function(exp, cfgs[0], sorted(numbers), length)
                key = ("group", exp, config, tuple(sorted(numbers)), length)
                compiled[length] = programs.compiled(key, jax.jit(fn, out_shardings=sharding), carry, numbers)
            else:
                key = ("variant", exp, config, length)
                fn = jax.jit(chunk_function(exp, cfgs[0], length), out_shardings=sharding)
                compiled[length] = programs.compiled(key, fn, carry)
            compile_time += time.perf_counter() - t0  # near 0 for a program this process holds
        t0 = time.perf_counter()
        if grouped:
            carry, m = compiled[length](carry, numbers)
            m = to_host(m)  # blocks until the chunk is done; [variants, seeds, length, ...]
            carries = split(carry) if any(r.ckpt is not None for r in runs) else [None] * len(runs)
            parts = [(c, {k: x[v] for k, x in m.items()}) for v, c in enumerate(carries)]
        else:
            carry, m = compiled[length](carry)
            parts = [(carry, to_host(m))]  # blocks until the chunk is done
        elapsed = time.perf_counter() - t0
        done += length
        for run, (c, part), prog in zip(runs, parts, progress, strict=True):
            run.chunk_times.append(elapsed)
            run.metrics_parts.append(part)
            run.done = done
            if run.ckpt is not None:
                so_far = {k: np.concatenate([p[k] for p in run.metrics_parts], axis=1) for k in part}
                run.metrics_parts = [so_far]
                # a copy of the list: orbax may write the JSON after this loop has appended to it
                meta = {"fingerprint": run.fp, "episodes_done": done, "chunk_times_s": list(run.chunk_times)}
                meta["calls"] = run.calls + [this_call()]
                run.ckpt.save(done, c, so_far, meta)
            if prog is not None:
                prog(done, episodes)
        chunks_run += 1
        stop = stop_after_chunks is not None and chunks_run >= stop_after_chunks
        if (stop or (deadline is not None and time.perf_counter() >= deadline)) and done < episodes:
            break
    out = []
    group = tuple(names) if grouped else ()
    for run in runs:
        if run.ckpt is not None:
            run.ckpt.close()
        keys_m = run.metrics_parts[0].keys() if run.metrics_parts else {}
        metrics = {k: np.concatenate([p[k] for p in run.metrics_parts], axis=1)[: run.seeds] for k in keys_m}
        wall = time.perf_counter() - t_start
        calls = run.calls + ([this_call()] if done > resumed_from else [])
        out.append(VariantResult(metrics, wall, compile_time, run.chunk_times, resumed_from, group, calls))
    return out


def run_variants(
    exp: Experiment,
    cfgs: dict[str, Any],
    *,
    ckpt_dirs: dict[str, Path | None],
    group: bool = False,
    on_variant=None,
    deadline: float | None = None,
    **kw,
) -> dict[str, VariantResult]:
    """Run variants one after another or, with ``group``, each :func:`groups` entry as one program
    (:func:`run_group`, whose arguments ``kw`` passes on); ``on_variant(variant, result)`` as each finishes.
    Variants not started by the ``deadline`` are skipped (the first runs at least one chunk).
    Returns ``{variant: VariantResult}``."""
    out = {}
    for names in groups(cfgs) if group else [[n] for n in cfgs]:
        if deadline is not None and out and time.perf_counter() >= deadline:
            break  # the first variant always runs at least one chunk
        dirs = {n: ckpt_dirs[n] for n in names}
        done = run_group(exp, {n: cfgs[n] for n in names}, ckpt_dirs=dirs, deadline=deadline, **kw)
        for name, res in done.items():
            if on_variant is not None:
                on_variant(name, res)
        out.update(done)
    return out
