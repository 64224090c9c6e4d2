"""The seed slices a sweep still needs, each of at most ``--chains`` chains (variants x seeds).

A sweep longer than one machine's time runs as seed slices (:mod:`lapsrl_mjx.slices`), and the variants
of a sweep that groups them (``group = true``) run as one program when they share a slice's seeds. This
reads which seeds of each variant ``OUT/<sweep>/`` holds finished, for the sweep's settings as they are
now (the variant's own folder, or its finished slices: :func:`lapsrl_mjx.store.finished`), and plans the
rest in as few slices as it finds (:func:`plan`): from the earliest missing seed up or from the latest
down, the variants of one group that miss a seed together, as many seeds as ``--chains`` allows and the
variants still miss. Each line is a ``SLICE`` value for
``benchmarks/gpu/gpu_paper.sh`` (phase ``reacher_slice``; ``SLICE=next`` there takes the first, from
``--next``), or ``--variants V --seed-range A:B`` for ``lapsrl-mjx run``. With ``--rows`` (a
``benchmarks/studies/mlp_chain.py --out`` file with rows at several chain counts) each slice also gets
its sampler's time: ``episodes - 1`` samplings of the sweep's ``fixed_steps`` SARAH-LD steps at the step
time interpolated linearly in the chains (:mod:`benchmarks.tools.sampler_time`'s estimate), and the
GPU time its calls take: the sampler's time x ``WALL_PER_SAMPLER`` (the planning, the env steps, the
compiling and the calls' restarts) plus ``START_SECONDS`` (a machine's start and the transfers). With
``--seconds S`` the slices are of the most chains (up to ``--chains``) for which each slice fits ``S``
seconds of GPU time: a plan of sessions with that much each, the first of them to run now.

With ``--state DIR`` (a results folder of runs still in progress, e.g. the ``results/paper`` of a GPU
call's state, unpacked) the slices there count too: those it finished (not yet in ``OUT``: ``lapsrl-mjx
record`` them) as finished, and those a time limit stopped (:func:`lapsrl_mjx.slices.progress`)
as the first to run, resumed from their checkpoints (carry the state), the variants of one group that
stopped at the same seeds and episode as one slice, with the sampler's time for their episodes left.
With ``--seconds`` the slices planned after them fit what those leave of the first session.

    python3 -m benchmarks.tools.slice_plan sweeps/reacher.toml docs/results/paper --chains 25 \
        --rows docs/results/gpu/mlp_chain_slices_cmdbuf_h100.json [--seconds 1500 --next]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from benchmarks.tools import sampler_time
from lapsrl_mjx import grouping, slices, store, sweeps

# The record's slices on one H100 (docs/performance.md, "Seed slices of the Reacher LaPSRL sweep"): the
# calls' wall time over the sampler's estimate, 741 s against 636 (5 chains), 1,073 s against 934 (18).
WALL_PER_SAMPLER = 1.17
START_SECONDS = 100  # a machine's start and the calls' transfers (about 86 s on one H200)
# A stopped slice resumed on a machine already started: its call's own time beside its chunks, the
# imports, the compiling (12.2 s from the compilation cache in the last call of the record's slice of
# seeds 18-24: tools.run_times) and the packing of the state.
RESUME_SECONDS = 50


def missing_seeds(sweep_dir: Path, sweep) -> dict[str, list[int]]:
    """``{variant: seeds (sorted)}`` that ``sweep_dir`` lacks finished, for every variant of ``sweep``."""
    out = {}
    for name, cfg in sweep.variants.items():
        if store.finished(sweep_dir / name, cfg, sweep):
            out[name] = []
            continue
        have = set()
        for a, b in slices.finished_slices(sweep_dir, name, cfg, sweep):
            have.update(range(a, b))
        out[name] = [s for s in range(sweep.seeds) if s not in have]
    return out


def in_progress(
    state_dir: Path, sweep, groups: list[list[str]]
) -> tuple[dict[str, list[int]], list[tuple[list[str], int, int, int]]]:
    """What ``state_dir`` (a results folder of runs in progress) holds of ``sweep``: ``({variant: seeds
    of its finished slices}, [(variants, A, B, episodes done)])``, the second its slices that a time
    limit stopped, the variants of one group that stopped at the same seeds and episode together (in
    group order), by their first seed."""
    done, stopped = {}, {}
    for name, cfg in sweep.variants.items():
        runs = {ab: e for ab, (_, e) in slices.progress(state_dir, name, cfg, sweep).items()}
        done[name] = sorted(s for (a, b), e in runs.items() if e == sweep.episodes for s in range(a, b))
        stopped |= {(name, a, b): e for (a, b), e in runs.items() if e < sweep.episodes}
    resume = []
    for group in groups:
        for key in sorted({(a, b, e) for (v, a, b), e in stopped.items() if v in group}):
            a, b, e = key
            resume.append(([v for v in group if stopped.get((v, a, b)) == e], a, b, e))
    return done, sorted(resume, key=lambda r: (r[1], r[2]))


def plan(
    missing: dict[str, list[int]], groups: list[list[str]], chains: int
) -> list[tuple[list[str], int, int]]:
    """Slices ``(variants, A, B)`` that run every seed of ``missing``, each at most ``chains`` chains,
    as few as the two greedy orders find: from the earliest missing seed up (:func:`upward`), or from
    the latest down (the same on the seeds mirrored, its slices in the order found), which groups the
    variants whose missing seeds end together but start apart (one variant of a group behind the others);
    the upward plan where both have as many slices."""
    if chains < 1:
        raise ValueError(f"chains must be at least 1, got {chains}")
    up = upward(missing, groups, chains)
    top = max((s for seeds in missing.values() for s in seeds), default=0)
    mirrored = {v: [top - s for s in seeds] for v, seeds in missing.items()}
    down = [(names, top + 1 - b, top + 1 - a) for names, a, b in upward(mirrored, groups, chains)]
    return down if len(down) < len(up) else up


def upward(
    missing: dict[str, list[int]], groups: list[list[str]], chains: int
) -> list[tuple[list[str], int, int]]:
    """The greedy plan from the earliest missing seed up: that seed first, with the variants of its
    group that miss it too (in group order, as many as ``chains`` holds), over the seeds from it that
    all of them miss, up to ``chains // k``."""
    todo = {v: sorted(s) for v, s in missing.items() if s}
    group_of = {v: g for g in groups for v in g}
    out = []
    while todo:
        start = min(s[0] for s in todo.values())
        first = next(v for g in groups for v in g if v in todo and todo[v][0] == start)
        names = [v for v in group_of.get(first, [first]) if v in todo and todo[v][0] == start][:chains]
        stop = start + 1
        while stop - start < chains // len(names) and all(stop in todo[v] for v in names):
            stop += 1
        out.append((names, start, stop))
        for v in names:
            todo[v] = [s for s in todo[v] if s >= stop]
            if not todo[v]:
                del todo[v]
    return out


def spec(sweep: str, names: list[str], a: int, b: int) -> str:
    """A slice as ``gpu_paper.sh``'s ``SLICE`` names it: ``SWEEP/V1,V2:A:B``."""
    return f"{sweep}/{','.join(names)}:{a}:{b}"


def step_time(rows: list[dict], chains: int) -> float:
    """us a SARAH-LD step of ``chains`` chains, linear in the chains through the benchmark ``rows``
    (``chains``, ``us_per_step``; beyond their range, the line through the two nearest)."""
    pts = sorted({int(r["chains"]): float(r["us_per_step"]) for r in rows if "chains" in r}.items())
    if len(pts) < 2:
        raise ValueError("the rows give step times at fewer than two chain counts")
    x, y = np.array([c for c, _ in pts], float), np.array([t for _, t in pts])
    i = int(np.clip(np.searchsorted(x, chains), 1, len(x) - 1))
    return float(y[i - 1] + (y[i] - y[i - 1]) * (chains - x[i - 1]) / (x[i] - x[i - 1]))


def device_seconds(sampler_seconds: float) -> float:
    """The GPU time a slice's calls take for ``sampler_seconds`` of its sampler's estimate."""
    return WALL_PER_SAMPLER * sampler_seconds + START_SECONDS


def slice_seconds(timing, sweep, n: int, done: int = 0) -> tuple[float, float]:
    """``(us a step, the sampler's seconds)`` of a slice of ``n`` chains with ``done`` of its episodes
    run (the first episode samples nothing), from ``timing``."""
    rows, _, steps = timing
    us = step_time(rows, n)
    return us, sampler_time.estimate(us, sweep.episodes - max(done, 1), steps)


def resume_seconds(sampler_seconds: float) -> float:
    """The GPU time a stopped slice's resumed call takes, on a machine already started."""
    return WALL_PER_SAMPLER * sampler_seconds + RESUME_SECONDS


def chains_within(missing, groups, timing, sweep, chains: int, seconds: float) -> int | None:
    """The most chains, up to ``chains``, whose planned slices each fit ``seconds`` of GPU time, a
    plan of sessions with that much each (``None``: not even one chain's slice fits)."""
    for c in range(chains, 0, -1):
        largest = max(len(names) * (b - a) for names, a, b in plan(missing, groups, c))
        if device_seconds(slice_seconds(timing, sweep, largest)[1]) <= seconds:
            return c
    return None


def line(sweep, timing, names: list[str], a: int, b: int, done: int | None = None) -> str:
    """A slice's line of the listing: its ``SLICE`` value, chains and, with ``timing``, its sampler's
    and GPU time; ``done``: the episodes it ran before a time limit stopped it (resumed)."""
    n = len(names) * (b - a)
    note = f"{n} chains" + ("" if done is None else f", at episode {done} of {sweep.episodes}")
    if timing is not None:
        us, s = slice_seconds(timing, sweep, n, done or 0)
        took = (
            f"{device_seconds(s):,.0f} s"
            if done is None
            else f"{resume_seconds(s):,.0f} s on a machine already started"
        )
        note += f"; sampler about {s:,.0f} s at {us:.1f} us a step, GPU time about {took}, {timing[1]}"
    return f"  {spec(sweep.name, names, a, b)}   ({note})"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sweep", help="the sweep file, e.g. sweeps/reacher.toml")
    p.add_argument("out", help="the results folder that holds OUT/<sweep>/ (e.g. docs/results/paper)")
    p.add_argument("--chains", type=int, default=25, help="chains a slice at most (default 25)")
    p.add_argument("--set", action="append", default=[], help="KEY=VALUE override (as lapsrl-mjx run)")
    p.add_argument(
        "--next", action="store_true", help="print only the first slice's SLICE value (none: all done)"
    )
    p.add_argument("--rows", default=None, help="an mlp_chain.py --out file: each slice's sampler time")
    p.add_argument(
        "--seconds", type=float, default=None, help="GPU time a session: slices that each fit it (--rows)"
    )
    p.add_argument(
        "--state",
        default=None,
        help="a results folder of runs in progress (holding <sweep>/): its slices stopped early run first",
    )
    args = p.parse_args(argv)
    if args.chains < 1:
        p.error(f"--chains must be at least 1, got {args.chains}")
    if args.seconds is not None and (args.rows is None or not args.seconds > 0):
        p.error("--seconds needs --rows and a positive number of seconds")
    sweep = sweeps.load(args.sweep, args.set)
    timing = None
    if args.rows:
        steps = getattr(getattr(next(iter(sweep.variants.values())), "schedule", None), "fixed_steps", None)
        if not isinstance(steps, int):
            p.error("--rows: the sweep's schedule has no fixed number of steps (fixed_steps)")
        try:
            doc = json.loads(Path(args.rows).read_text())
            rows, device = doc["rows"], sampler_time.device_name(doc)
            step_time(rows, 1)
        except (OSError, KeyError, TypeError, ValueError) as err:
            p.error(f"--rows {args.rows}: {err}")
        timing = (rows, device, steps)
    missing = missing_seeds(Path(args.out) / sweep.name, sweep)
    groups = grouping.groups(sweep.variants) if sweep.group else [[v] for v in sweep.variants]
    resume, ready = [], {}
    if args.state is not None:
        if not Path(args.state).is_dir():
            p.error(f"--state {args.state}: no such folder")
        ready, resume = in_progress(Path(args.state) / sweep.name, sweep, groups)
        # a stopped slice of seeds the record holds finished is not run again, nor its finished ones listed
        lacks = {v: set(seeds) for v, seeds in missing.items()}
        resume = [([v for v in n if {*range(a, b)} <= lacks[v]], a, b, e) for n, a, b, e in resume]
        resume = [r for r in resume if r[0]]
        ready = {v: [s for s in seeds if s in lacks[v]] for v, seeds in ready.items()}
    lacking = {v: sorted(set(seeds) - set(ready.get(v, ()))) for v, seeds in missing.items()}  # the table's
    taken = {(v, s) for names, a, b, _ in resume for v in names for s in range(a, b)}
    missing = {v: [s for s in seeds if (v, s) not in taken] for v, seeds in lacking.items()}
    chains, seconds = args.chains, args.seconds
    if seconds is not None and resume:  # the first session resumes them, the machine already started
        seconds -= sum(
            resume_seconds(slice_seconds(timing, sweep, len(v) * (b - a), e)[1]) for v, a, b, e in resume
        )
    if seconds is not None and any(missing.values()):
        fits = chains_within(missing, groups, timing, sweep, chains, seconds) if seconds > 0 else None
        if fits is None:
            print(
                f"slice_plan: no slice fits {seconds:,.0f} s of GPU time: one chain's takes about "
                f"{device_seconds(slice_seconds(timing, sweep, 1)[1]):,.0f} s",
                file=sys.stderr,
            )
            return 1
        chains = fits
    todo = plan(missing, groups, chains)
    if args.next:
        for names, a, b in [r[:3] for r in resume][:1] or todo[:1]:
            print(spec(sweep.name, names, a, b))
        return 0
    print(f"{sweep.name} ({args.sweep}, {sweep.seeds} seeds) in {args.out}:")
    print("\n| variant | seeds finished | seeds to run |\n| --- | --- | --- |")
    for v, left in lacking.items():
        done = [s for s in range(sweep.seeds) if s not in set(left)]
        print(f"| {v} | {slices.runs_text(done) or '-'} | {slices.runs_text(left) or '-'} |")
    if any(ready.values()):
        print(f"\nfinished in {args.state}, not yet in {args.out} (lapsrl-mjx record them):")
        for v, seeds in ready.items():
            if seeds:
                print(f"  {v}: seeds {slices.runs_text(seeds)}")
    if resume:
        print(f"\nstopped by a time limit in {args.state}: resume first, with its checkpoints (SLICE=...):")
        for names, a, b, e in resume:
            print(line(sweep, timing, names, a, b, e))
    if not todo:
        if not resume:
            print("\nevery seed of every variant is finished")
        return 0
    within = ""
    if seconds is not None:
        less = f": {args.seconds:,.0f} less the resumed slices" if resume else ""
        within = f" (each within {seconds:,.0f} s of GPU time{less})"
    print(f"\n{len(todo)} slice(s) of at most {chains} chains{within}, in order (SLICE=...):")
    for names, a, b in todo:
        print(line(sweep, timing, names, a, b))
    return 0


if __name__ == "__main__":
    sys.exit(main())
