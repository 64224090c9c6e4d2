"""The results folder of sweeps and its checkpoints: the layout, what "finished" means, and
:func:`run_sweep`, the one library function that runs a sweep into it (``lapsrl-mjx run`` and
``lapsrl-mjx reproduce`` both call it).

Layout, for ``OUT`` and a checkpoint root ``CKPT``::

    OUT/<sweep>/sweep.json                       the sweep, resolved: every listed variant's config
    OUT/<sweep>/<variant>/summary.json           a variant's record (variant_record)
    OUT/<sweep>/<variant>/metrics.npz            its metrics, [seeds, episodes, ...]
    OUT/<sweep>/<variant>.seeds_A_B/             a seed slice of it (slices.py), merged once they cover
    CKPT/<sweep>/<variant or slice folder>/      orbax checkpoints (runner, checkpointing.py)

A variant is finished in ``OUT/<sweep>`` when its summary.json has the same config, seeds, episodes
and base seed as the loaded sweep's and every episode done (:func:`variant_done`); a sweep is
complete when sweep.json lists every selected variant and each is finished (:func:`sweep_complete`).
"""

from __future__ import annotations

import contextlib
import json
import shutil
import sys
import time
from pathlib import Path

from lapsrl_mjx import results, settings


def finished(folder: Path, cfg, sweep) -> bool:
    """Whether ``folder`` (a variant's or a seed slice's) holds the finished results of this config: its
    summary.json has the same config, seeds, episodes and base seed, and every episode done (a run
    stopped by its time limit writes a partial result, which is not finished)."""
    done = episodes_of(folder, cfg, sweep)
    return done is not None and done == sweep.episodes


def episodes_of(folder: Path, cfg, sweep) -> int | None:
    """The episodes ``folder`` holds of this config (its summary.json's ``episodes_done``: all of them
    when finished, fewer for a run its time limit stopped), or ``None`` where it holds no result of the
    same config, seeds, episodes and base seed."""
    if not (folder / "metrics.npz").exists() or not (folder / "summary.json").exists():
        return None
    done = json.loads((folder / "summary.json").read_text())
    if "episodes" not in done or any(done.get(k) != getattr(sweep, k) for k in ("seeds", "episodes", "seed")):
        return None
    # the settings it ran with, read as the config is now (settings.build, lenient): settings the package
    # no longer has were options of the same chain and are left out, settings added since take their
    # default (the behaviour before they existed), flat names of older folders find their parts
    try:
        have = settings.build(type(cfg), done.get("config") or {}, lenient=True)
    except (TypeError, ValueError):
        return None
    return results.episodes_done(done) if settings.to_dict(have) == settings.to_dict(cfg) else None


def variant_done(results_dir: Path, name: str, cfg, sweep) -> bool:
    """Whether ``results_dir/name`` holds the variant's finished results (:func:`finished`)."""
    return finished(results_dir / name, cfg, sweep)


def sweep_complete(results_dir: Path, sweep) -> bool:
    """Whether ``results_dir`` holds every selected variant of ``sweep`` (a loaded Sweep), sweep.json too."""
    f = results_dir / "sweep.json"
    if not f.exists():
        return False
    record = json.loads(f.read_text())
    if any(record.get(k) != getattr(sweep, k) for k in ("experiment", "seeds", "episodes", "seed")):
        return False
    return all(n in record.get("variants", {}) for n in sweep.variants) and all(
        variant_done(results_dir, n, c, sweep) for n, c in sweep.variants.items()
    )


def add_finished(results_dir: Path, sweep) -> None:
    """List in sweep.json the variants finished in earlier calls that it lacks, writing it if there is none
    (a call cut off before the sweep's end writes no sweep.json, and the next call runs only the
    unfinished variants, or none)."""
    f = results_dir / "sweep.json"
    keys = ("name", "path", "experiment", "description", "seeds", "episodes", "chunk", "seed")
    fresh = {k: getattr(sweep, k) for k in keys} | {"variants": {}, "wall_time_s": None}
    record = json.loads(f.read_text()) if f.exists() else fresh
    if any(record.get(k) != getattr(sweep, k) for k in ("experiment", "seeds", "episodes", "seed")):
        return
    have = dict(record.get("variants", {}))
    for n, c in sweep.variants.items():
        if n not in have and variant_done(results_dir, n, c, sweep):
            have[n] = json.loads((results_dir / n / "summary.json").read_text())["config"]
    rank = {n: i for i, n in enumerate(sweep.declared)}
    record["variants"] = dict(sorted(have.items(), key=lambda kv: rank.get(kv[0], len(rank))))
    if record.get("wall_time_s") is None:  # written here: the variants' own wall times, added up
        walls = [json.loads((results_dir / n / "summary.json").read_text())["wall_time_s"] for n in have]
        record["wall_time_s"] = float(sum(walls))
    tmp = f.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    tmp.replace(f)


def prune(ckpt_dir: Path, results_dir: Path, sweep) -> None:
    """Delete the checkpoints of every variant of ``sweep`` whose results in ``results_dir`` are finished."""
    for n, c in sweep.variants.items():
        if variant_done(results_dir, n, c, sweep):
            shutil.rmtree(ckpt_dir / n, ignore_errors=True)


@contextlib.contextmanager
def locked(path: Path):
    """An exclusive advisory lock on ``path`` (POSIX; elsewhere no lock: run variants one at a time)."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    with open(path, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        yield


def merge_variants(path: Path, record: dict) -> dict:
    """Variants already in ``path`` from an earlier run of the same sweep (same experiment, seeds,
    episodes and base seed, e.g. one started with ``--variants``) stay listed beside the new ones."""
    if not path.exists():
        return record["variants"]
    old = json.loads(path.read_text())
    same = all(old.get(k) == record[k] for k in ("experiment", "seeds", "episodes", "seed"))
    if not same:
        return record["variants"]
    kept = {k: v for k, v in old.get("variants", {}).items() if (path.parent / k / "metrics.npz").exists()}
    return {**kept, **record["variants"]}


def variant_record(sweep, name: str, res) -> dict:
    """The ``summary.json`` record of one finished variant (its config, timings, the experiment's
    summary row, versions and device)."""
    from lapsrl_mjx import experiments

    exp = experiments.get(sweep.experiment)
    cfg = sweep.variants[name]
    ge = res.metrics.get("grad_evals")
    return {
        "sweep": sweep.name,
        "experiment": sweep.experiment,
        "variant": name,
        "config": settings.to_dict(cfg),
        "seeds": sweep.seeds,
        "episodes": sweep.episodes,
        "episodes_done": int(next(iter(res.metrics.values())).shape[1]) if res.metrics else 0,
        "chunk": sweep.chunk,
        "seed": sweep.seed,
        **({"seed_range": list(sweep.seed_range)} if sweep.seed_range else {}),
        **({"group": list(res.group)} if res.group else {}),
        "resumed_from": res.resumed_from,
        "wall_time_s": res.wall_time_s,
        "compile_time_s": res.compile_time_s,
        "chunk_times_s": res.chunk_times_s,
        "calls": res.calls,
        "grad_evals_total": None if ge is None else int(ge.astype("int64").sum()),
        "grad_evals_per_seed_episode": None if ge is None else float(ge.mean()),
        "nonfinite_samples": int(res.metrics["nonfinite"].sum()) if "nonfinite" in res.metrics else None,
        "summary": exp.summary(res.metrics, cfg),
        "versions": results.versions(),
        "device": results.device_info(),
        **({"environment": env} if (env := exp.environment and exp.environment(cfg)) else {}),
    }


def sweep_record(sweep, wall_time_s: float) -> dict:
    """The ``sweep.json`` record of a run: the sweep's settings and every selected variant's config."""
    return {
        "name": sweep.name,
        "path": sweep.path,
        "experiment": sweep.experiment,
        "description": sweep.description,
        "seeds": sweep.seeds,
        "episodes": sweep.episodes,
        "chunk": sweep.chunk,
        "seed": sweep.seed,
        **({"group": True} if sweep.group else {}),
        "variants": {name: settings.to_dict(cfg) for name, cfg in sweep.variants.items()},
        "wall_time_s": wall_time_s,
    }


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


def run_sweep(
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
    """Run a loaded sweep (``sweeps.load``; its ``variants`` are those to run, a seed slice where
    ``seed_range`` is set) into ``out/<sweep>/``, checkpoints under ``checkpoints/<sweep>/``.

    Each variant's results are written as it finishes (partial where ``time_limit`` stopped it);
    slices that now cover every seed are merged; sweep.json lists the finished variants beside those
    of earlier runs; with ``report`` the sweep's figure and summary are drawn. Progress goes to
    stderr: a bar, or with ``quiet`` one line per chunk.

    Args:
        sweep: a ``sweeps.Sweep``.
        out: the results root.
        checkpoints: the checkpoint root, or ``None`` for no checkpoints.
        resume: continue each variant from its newest checkpoint.
        fresh: delete the variants' checkpoints first.
        time_limit: seconds from now: stop after the chunk that ends past it (checkpoint kept).
        quiet: no progress bar.
        report: draw the sweep's report when done.

    Returns:
        0, or 2 where a checkpoint of another configuration (or one without ``resume``) is in the way.
    """
    from lapsrl_mjx import mesh, runner  # imports jax

    mesh.maybe_initialize_distributed()
    import jax

    from lapsrl_mjx import results, slices, sweeps

    t0 = time.perf_counter()
    out_dir = Path(out) / sweep.name
    ckpt_root = None if checkpoints is None else Path(checkpoints) / sweep.name
    folders = {  # the variant's results and checkpoints, or its slice's
        n: sweeps.folder_name(n, sweep.seed_range) for n in sweep.variants
    }
    if fresh and ckpt_root is not None:
        for name in sweep.variants:
            shutil.rmtree(ckpt_root / folders[name], ignore_errors=True)
    is_main = jax.process_index() == 0
    _say(
        f"{sweep.name}: experiment {sweep.experiment}, {len(sweep.variants)} variant(s), "
        f"{sweep.seeds} seeds"
        + (f" (this run: {sweep.seed_range[0]}..{sweep.seed_range[1] - 1})" if sweep.seed_range else "")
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

    def finished(name, cfg, res):
        if bar is not None and res.resumed_from:
            bar.write(f"{name}: resumed at episode {res.resumed_from}")
        done = next(iter(res.metrics.values())).shape[1] if res.metrics else 0
        if done < sweep.episodes and is_main:
            _say(f"{name}: stopped at {done}/{sweep.episodes} episodes (time limit); --resume continues")
        if is_main:
            record = variant_record(sweep, name, res)
            results.write_variant(out_dir / folders[name], res.metrics, record)

    try:
        deadline = None if time_limit is None else t0 + time_limit
        runner.run_sweep(
            sweep,
            ckpt_root=ckpt_root,
            resume=resume,
            progress=progress,
            on_variant=finished,
            deadline=deadline,
        )
    except runner.CheckpointMismatch as err:
        _say(f"lapsrl-mjx: error: {err}")
        return 2
    finally:
        if bar is not None:
            bar.close()
    if not is_main:
        return 0
    record = sweep_record(sweep, time.perf_counter() - t0)
    if sweep.seed_range:  # only the variants whose slices now cover every seed enter sweep.json
        whole = [n for n, c in sweep.variants.items() if slices.merge(out_dir, n, c, sweep)]
        for n in whole:
            _say(f"{n}: slices cover all {sweep.seeds} seeds, merged into {out_dir / n}/")
        record["variants"] = {n: v for n, v in record["variants"].items() if n in whole}
        if not whole:
            _say(f"results: {out_dir}/ (slice {sweep.seed_range[0]}:{sweep.seed_range[1]})")
            return 0
    out_dir.mkdir(parents=True, exist_ok=True)
    with locked(out_dir / ".sweep.lock"):  # runs of other variants may finish at the same time
        merged = merge_variants(out_dir / "sweep.json", record)
        rank = {name: i for i, name in enumerate(sweep.declared)}  # the sweep file's order
        record["variants"] = dict(sorted(merged.items(), key=lambda kv: rank.get(kv[0], len(rank))))
        results.write_json(out_dir / "sweep.json", record)
    _say(f"results: {out_dir}/")
    if report:
        from lapsrl_mjx import report as sweep_report

        for path in sweep_report.make_report(out_dir):
            _say(f"wrote {path}")
        print((out_dir / "summary.md").read_text())
    return 0
