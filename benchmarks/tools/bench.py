"""``python3 -m benchmarks.tools.bench SWEEP [options]`` (from the repo root): wall time of one chunk against
the number of vmapped seeds.

For each seed count in ``--seeds`` it compiles one variant's chunk, plays ``--start`` episodes untimed (the
sampler's cost grows with the data), warms up, then times ``--repeats`` calls from the same carry (the
median; compile reported apart). It also times ``--loop-seeds`` seeds as a Python loop of single-seed
calls, and with ``--group`` the variant's group as the one program ``run`` gives it ("x alone"). Ratios
are against one seed; "Langevin steps" is the most SARAH-LD steps one seed took (the loop's: their sum),
so "us / step" is the wall time of one step of the vmapped chain.

    python3 -m benchmarks.tools.bench sweeps/cartpole.toml      # a chunk's time at 1/10/50/200 seeds
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from lapsrl_mjx import experiments, grouping, mesh, results, runner, store, sweeps
from lapsrl_mjx.cli import _sweep_path


def _max_steps(metrics) -> int | None:
    """The most Langevin steps one seed took in a chunk (metrics [..., seeds, chunk]); None if exact."""
    if "langevin_steps" not in metrics:
        return None
    return int(np.asarray(metrics["langevin_steps"]).sum(axis=-1).max())


def _timed(fn, carry, repeats: int) -> tuple[float, int | None]:
    out = fn(carry)
    jax.block_until_ready(out)
    steps = _max_steps(out[1])
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(carry))
        times.append(time.perf_counter() - t0)
    return statistics.median(times), steps


def _advance(exp, cfg, carry, episodes: int, sharding):
    if episodes <= 0:
        return carry
    fn = jax.jit(runner.chunk_function(exp, cfg, episodes), out_shardings=sharding)
    return jax.block_until_ready(fn(carry)[0])


def bench_chunk(
    exp,
    cfg,
    *,
    seeds_list,
    loop_seeds: int,
    chunk: int,
    repeats: int,
    base_seed: int = 0,
    start: int = 0,
    loop_repeats: int | None = None,
    group: list | None = None,
    on_program=None,
):
    """The rows of the table (module docstring); ``on_program(row, fn, carry)`` is called on each vmapped
    and group row with its compiled chunk and carry (``fn(carry)`` runs one more chunk)."""
    seeds_mesh = mesh.seed_mesh()
    sharding = NamedSharding(seeds_mesh, PartitionSpec(mesh.SEED_AXIS))
    ndev = seeds_mesh.devices.size
    rows = []

    def compiled_for(count):
        keys = jax.device_put(mesh.seed_keys(base_seed, count), sharding)
        carry = jax.jit(runner.init_function(exp, cfg), out_shardings=sharding)(keys)
        carry = _advance(exp, cfg, carry, start, sharding)
        t0 = time.perf_counter()
        fn = jax.jit(runner.chunk_function(exp, cfg, chunk), out_shardings=sharding).lower(carry).compile()
        return fn, carry, time.perf_counter() - t0

    def group_compiled_for(count):
        # the untimed episodes run as the group's program too: one compile, not one per variant
        keys = jax.device_put(mesh.seed_keys(base_seed, count), sharding)
        carries = [jax.jit(runner.init_function(exp, c), out_shardings=sharding)(keys) for c in group]
        carry, stacked = grouping.stack_carries(carries, seeds_mesh)
        numbers = grouping.traced_numbers(group)

        def compiled(length):
            fn = grouping.group_chunk_function(exp, group[0], sorted(numbers), length)
            return jax.jit(fn, out_shardings=stacked).lower(carry, numbers).compile()

        t0 = time.perf_counter()
        fn = compiled(chunk)
        ct = time.perf_counter() - t0
        if start > 0:
            advance = fn if start == chunk else compiled(start)
            carry = jax.block_until_ready(advance(carry, numbers)[0])
        return (lambda c: fn(c, numbers)), carry, ct

    on_program = on_program or (lambda row, fn, carry: None)
    for s in seeds_list:
        padded = mesh.padded_seed_count(s, ndev)
        fn, carry, ct = compiled_for(padded)
        chunk_s, steps = _timed(fn, carry, repeats)
        rows.append({"mode": "vmap", "seeds": s, "chunk_s": chunk_s, "compile_s": ct, "max_steps": steps})
        on_program(rows[-1], fn, carry)
        if group is not None and len(group) > 1:
            gfn, gcarry, gct = group_compiled_for(padded)
            g_s, g_steps = _timed(gfn, gcarry, repeats)
            mode = f"group of {len(group)} ({g_s / chunk_s:.2f}x alone)"
            rows.append({"mode": mode, "seeds": s, "chunk_s": g_s, "compile_s": gct, "max_steps": g_steps})
            rows[-1]["group_size"] = len(group)
            on_program(rows[-1], gfn, gcarry)
    if loop_seeds > 0:  # single seeds in a Python loop (one device), each a slice of one vmapped advance
        single = jax.sharding.SingleDeviceSharding(jax.devices()[0])
        keys = mesh.seed_keys(base_seed, loop_seeds)
        batch = jax.jit(runner.init_function(exp, cfg), out_shardings=single)(keys)
        batch = _advance(exp, cfg, batch, start, single)
        carries = [jax.tree.map(lambda x, i=i: x[i : i + 1], batch) for i in range(loop_seeds)]
        fn1 = jax.jit(runner.chunk_function(exp, cfg, chunk)).lower(carries[0]).compile()
        jax.block_until_ready(fn1(carries[0]))
        times = []
        for _ in range(repeats if loop_repeats is None else loop_repeats):
            t0 = time.perf_counter()
            outs = [fn1(c) for c in carries]
            jax.block_until_ready(outs)
            times.append(time.perf_counter() - t0)
        steps = [_max_steps(out[1]) for out in outs]  # read from the last timed pass, not a pass of its own
        steps = None if None in steps else sum(steps)  # the loop runs them one after another
        rows.append({"mode": "python loop", "seeds": loop_seeds, "chunk_s": statistics.median(times)})
        rows[-1] |= {"compile_s": 0.0, "max_steps": steps}
    one = next((r["chunk_s"] for r in rows if r["mode"] == "vmap" and r["seeds"] == 1), rows[0]["chunk_s"])
    for r in rows:
        r["ratio_to_1_seed"] = r["chunk_s"] / one
        r["seed_episodes_per_s"] = r.get("group_size", 1) * r["seeds"] * chunk / r["chunk_s"]
        r["us_per_step"] = 1e6 * r["chunk_s"] / r["max_steps"] if r["max_steps"] else None
    return rows


def format_table(rows, header: str) -> str:
    lines = [
        header,
        "| mode | seeds | chunk wall time (s) | ratio to 1 seed | seed-episodes/s | compile (s) "
        "| Langevin steps | us / step |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        steps = "-" if r.get("max_steps") is None else str(r["max_steps"])
        us = "-" if r.get("us_per_step") is None else f"{r['us_per_step']:.1f}"
        lines.append(
            f"| {r['mode']} | {r['seeds']} | {r['chunk_s']:.4f} | {r['ratio_to_1_seed']:.2f} | "
            f"{r['seed_episodes_per_s']:.1f} | {r['compile_s']:.1f} | {steps} | {us} |"
        )
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    """The options of ``python3 -m benchmarks.tools.bench``."""
    b = argparse.ArgumentParser(
        prog="python3 -m benchmarks.tools.bench",
        description="Wall time of one chunk against the number of seeds.",
    )
    b.add_argument("sweep", help="a sweep file or a name in sweeps/ (e.g. bandit)")
    b.add_argument("--variant", help="variant to time (default: the first non-exact one)")
    b.add_argument("--seeds", default="1,10,50,200", help="comma-separated seed counts")
    b.add_argument("--loop-seeds", type=int, default=50, help="seeds for the Python-loop baseline (0: none)")
    b.add_argument("--chunk", type=int, default=10, help="episodes in the timed chunk")
    b.add_argument("--repeats", type=int, default=3, help="timed repeats (median)")
    b.add_argument("--loop-repeats", type=int, help="timed repeats of the Python loop (default: --repeats)")
    b.add_argument(
        "--start", type=int, default=-1, help="episodes played untimed first (default: half the sweep's)"
    )
    b.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a setting")
    b.add_argument(
        "--group", action="store_true", help="also time the variant's group (one program) against it alone"
    )
    b.add_argument("--out", help="write the rows as JSON here")
    return b


def _fail(msg: str) -> int:
    print(f"bench: error: {msg}", file=sys.stderr)
    return 2


def run(args, on_program=None) -> int:
    """The command: the table of ``bench_chunk`` for ``parser()``'s ``args`` (``--out``: its rows as JSON);
    0 done, 2 bad input. ``on_program`` as ``bench_chunk``'s (benchmarks/tools/bench_profile.py)."""
    try:
        seeds_list = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        return _fail(f"--seeds: expected comma-separated seed counts, got {args.seeds!r}")
    if not seeds_list or min(seeds_list) < 1:
        return _fail(f"--seeds: expected seed counts of at least 1, got {args.seeds!r}")
    if args.loop_seeds < 0:
        return _fail(f"--loop-seeds: expected a seed count (0: no loop baseline), got {args.loop_seeds}")
    try:
        sweep = sweeps.load(_sweep_path(args.sweep), list(args.set), [args.variant] if args.variant else None)
    except ValueError as err:
        return _fail(str(err))
    exp = experiments.get(sweep.experiment)
    sweep_all = sweeps.load(_sweep_path(args.sweep), list(args.set)) if args.group else sweep
    name = args.variant or next(
        (n for n, c in sweep.variants.items() if getattr(c, "agent", "") != "psrl"),
        next(iter(sweep.variants)),
    )
    cfg = sweep.variants[name]
    chunk = min(args.chunk, cfg.episodes)
    start = cfg.episodes // 2 if args.start < 0 else args.start
    start = min(start, cfg.episodes - chunk)
    rows = bench_chunk(
        exp,
        cfg,
        seeds_list=seeds_list,
        loop_seeds=args.loop_seeds,
        chunk=chunk,
        repeats=args.repeats,
        loop_repeats=args.loop_repeats,
        start=start,
        group=next(
            list(map(sweep_all.variants.get, g)) for g in grouping.groups(sweep_all.variants) if name in g
        )
        if args.group
        else None,
        on_program=on_program,
    )
    dev = results.device_info()
    header = (
        f"bench {sweep.name}/{name}: one chunk of {chunk} episodes after {start} on "
        f"{dev['device_count']} x {dev['device_kind']} ({dev['platform']}), jax {jax.__version__}"
    )
    print(format_table(rows, header))
    if args.out:
        store.write_json(
            Path(args.out), {"header": header, "rows": rows, "device": dev, "versions": results.versions()}
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python3 -m benchmarks.tools.bench``: ``run`` on the command line's arguments."""
    return run(parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
