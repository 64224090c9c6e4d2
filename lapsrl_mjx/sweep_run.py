"""``lapsrl-mjx run`` (and each sweep of ``reproduce``): a loaded sweep through ``runner.run_variants`` into
its results folder (:mod:`lapsrl_mjx.store`), progress on stderr."""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

from lapsrl_mjx import results, settings, store


def variant_record(sweep, name: str, res) -> dict:
    """The ``summary.json`` record of one variant's run (``res``, a ``runner.VariantResult``)."""
    from lapsrl_mjx import experiments

    exp = experiments.get(sweep.experiment)
    cfg = sweep.variants[name]
    return {
        "sweep": sweep.name,
        "variant": name,
        **store.RunIdentity.of(sweep)._asdict(),
        "config": settings.to_dict(cfg),
        "episodes_done": int(next(iter(res.metrics.values())).shape[1]) if res.metrics else 0,
        "chunk": sweep.chunk,
        **({"seed_range": list(sweep.seed_range)} if sweep.seed_range else {}),
        **({"group": list(res.group)} if res.group else {}),
        "resumed_from": res.resumed_from,
        "wall_time_s": res.wall_time_s,
        "compile_time_s": res.compile_time_s,
        "chunk_times_s": res.chunk_times_s,
        "calls": res.calls,
        **results.metrics_record(exp, res.metrics, cfg),
        "versions": results.versions(),
        "device": results.device_info(),
        **({"environment": env} if (env := exp.environment and exp.environment(cfg)) else {}),
    }


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


def run(
    sweep,
    out: Path,
    checkpoints: Path | None,
    *,
    resume: bool = False,
    fresh: bool = False,
    time_limit: float | None = None,
    quiet: bool = False,
    report: bool = True,
) -> int:
    """Run a loaded ``sweeps.Sweep`` (its ``variants``, or a seed slice of them) into ``out/<sweep>/``,
    checkpoints under ``checkpoints/<sweep>/`` (``None``: none), as ``lapsrl-mjx run``'s options say.

    Each variant's results are written as it finishes (partial where ``time_limit``, seconds from now,
    stopped it); slices that now cover every seed are merged; sweep.json lists the finished variants.
    Returns 0, or 2 where a checkpoint of another configuration (or one without ``resume``) is in the way.
    """
    from lapsrl_mjx import mesh  # imports jax

    mesh.maybe_initialize_distributed()
    import jax

    from lapsrl_mjx import experiments, runner, slices

    t0 = time.perf_counter()
    out_dir = Path(out) / sweep.name
    folders = {n: store.folder_name(n, sweep.seed_range) for n in sweep.variants}  # or its slice's
    ckpt_root = None if checkpoints is None else Path(checkpoints) / sweep.name
    ckpt_dirs = {n: None if ckpt_root is None else ckpt_root / f for n, f in folders.items()}
    if fresh:
        for d in filter(None, ckpt_dirs.values()):
            shutil.rmtree(d, ignore_errors=True)
    is_main = jax.process_index() == 0
    start, stop = sweep.seed_range or (0, sweep.seeds)
    _say(
        f"{sweep.name}: experiment {sweep.experiment}, {len(sweep.variants)} variant(s), "
        f"{sweep.seeds} seeds"
        + (f" (this run: {start}..{stop - 1})" if sweep.seed_range else "")
        + f", {sweep.episodes} episodes in chunks of {sweep.chunk}, on {len(jax.devices())} x "
        f"{jax.devices()[0].device_kind}"
    )
    bar = None
    if not quiet and is_main:
        from tqdm import tqdm

        bar = tqdm(total=sweep.episodes * len(sweep.variants), unit="ep", file=sys.stderr, dynamic_ncols=True)
    last: dict[str, int] = {}

    def progress(name, done, total):
        if bar is not None:
            bar.set_description(name)
            bar.update(done - last.get(name, 0))
        elif is_main:  # quiet: one line per chunk, for logs
            _say(f"{name}: {done}/{total} episodes, {time.perf_counter() - t0:.1f} s")
        last[name] = done

    def write(name, res):
        if bar is not None and res.resumed_from:
            bar.write(f"{name}: resumed at episode {res.resumed_from}")
        done = next(iter(res.metrics.values())).shape[1] if res.metrics else 0
        if done < sweep.episodes and is_main:
            _say(f"{name}: stopped at {done}/{sweep.episodes} episodes (time limit); --resume continues")
        if is_main:
            store.write_variant(out_dir / folders[name], res.metrics, variant_record(sweep, name, res))

    try:
        runner.run_variants(
            experiments.get(sweep.experiment),
            sweep.variants,
            ckpt_dirs=ckpt_dirs,
            group=sweep.group,
            on_variant=write,
            deadline=None if time_limit is None else t0 + time_limit,
            seeds=stop - start,
            seed_start=start,
            base_seed=sweep.seed,
            episodes=sweep.episodes,
            chunk=sweep.chunk,
            resume=resume,
            progress=progress,
        )
    except runner.CheckpointMismatch as err:
        _say(f"lapsrl-mjx: error: {err}")
        return 2
    finally:
        if bar is not None:
            bar.close()
    if not is_main:
        return 0
    wall, names = time.perf_counter() - t0, list(sweep.variants)
    if sweep.seed_range:  # only the variants whose slices now cover every seed enter sweep.json
        names = [n for n, c in sweep.variants.items() if slices.merge(out_dir, n, c, sweep)]
        for n in names:
            _say(f"{n}: slices cover all {sweep.seeds} seeds, merged into {out_dir / n}/")
        if not names:
            _say(f"results: {out_dir}/ (slice {start}:{stop})")
            return 0
    store.list_run(out_dir, sweep, names, wall)
    _say(f"results: {out_dir}/")
    if report:
        from lapsrl_mjx import report as sweep_report

        for path in sweep_report.make_report(out_dir):
            _say(f"wrote {path}")
        print((out_dir / "summary.md").read_text())
    return 0
