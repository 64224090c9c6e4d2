"""The Reacher LaPSRL sweep with the CUDA kernel in its sampler (``benchmarks/kernels/cuda_sarah.py``), and
a run's statistics against a recorded one.

``run`` is ``lapsrl-mjx run`` (the same options: seed ranges, checkpoints, resume) with every model-based
agent's minibatch steps in the kernel, its other steps drawing the kernel's noise
(``cuda_sarah.sample_options``); it needs a GPU and ``nvcc``, and a results and checkpoint folder of its
own (the run's identity is the sweep's: an XLA run in the same folders would be resumed). ``compare``
prints, for every variant the two runs share (the run's seed ranges joined), the mean over seeds and its
standard error of a metric at some episodes in each run, and their difference in combined standard
errors (the kernel draws other random numbers than the XLA step: the comparison is statistical); and
the mean of the seed-by-seed differences with its standard error (a seed starts both runs from the same
states, so this difference leaves the spread between seeds out), with how many of either kind lie
beyond 2 standard errors and how many would by chance (Student's t).

    python3 -m benchmarks.studies.reacher_cuda run sweeps/reacher.toml --out results/cuda \\
        --checkpoints checkpoints/cuda [--seed-range 0:25] [--resume] [--full-gradient]
    python3 -m benchmarks.studies.reacher_cuda compare docs/results/paper/reacher results/cuda/reacher \\
        [--episodes 10 50 100] [--metrics return model_error train_nll] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

METRICS = ("return", "model_error", "train_nll")
EPISODES = (10, 50, 100)
BEYOND = 2.0  # a difference beyond this many combined standard errors is flagged


def kernel_options(
    original: Callable,
    block: int = 8,
    steps_fn: Callable | None = None,
    full: bool = False,
    grad_fn: Callable | None = None,
    splits: int = 1,
    defines: tuple[str, ...] = (),
    noise_only: bool = False,
) -> Callable:
    """``model_based.kernel_options`` with the CUDA kernel's options added where the sampler runs the
    hand-written gradient (``sampler.kernel`` not ``"xla"``); ``full``: the epochs' full gradients in the
    kernel too (``splits`` > 1: each one launch of the buffer's rows in that many parts a chain);
    ``defines``: the steps kernel's build macros (``SARAH_CLUSTER``, ``SARAH_ONE_BLOCK``: a chain on two
    blocks, on one, at any chain count); ``noise_only``: the XLA steps with the kernel's noise alone (its
    twin, ``cuda_sarah.noise``: the kernel's random numbers without its arithmetic); ``steps_fn``,
    ``grad_fn``: the kernel's stand-ins (``cuda_sarah.reference``'s and ``grad_reference``'s forms, for
    tests on the CPU)."""
    from benchmarks.kernels import cuda_sarah
    from benchmarks.kernels.pallas_sarah import MLPTarget

    def options(cfg, spec) -> dict:
        opts = original(cfg, spec)
        if not opts:  # the XLA gradients: the kernel is not asked for
            return opts
        if cfg.prior.kind != "gaussian":
            raise ValueError(f"the CUDA kernel samples under a Gaussian prior, got {cfg.prior.kind!r}")
        target = MLPTarget(
            tuple(spec.sizes(cfg.model)), cfg.model.activation, cfg.likelihood_std, cfg.prior.std
        )
        if noise_only:
            return {**opts, "noise": cuda_sarah.noise(target)}
        cuda = cuda_sarah.sample_options(
            target, block=block, steps_fn=steps_fn, full=full, grad_fn=grad_fn, splits=splits, defines=defines
        )
        return {**opts, **cuda}

    return options


def run(argv: list[str]) -> int:
    """``lapsrl-mjx run ARGV`` with the kernel in the model-based agents' sampler; options of its own in
    ``ARGV``: ``--full-gradient`` (the epochs' full gradients in the kernel too), ``--full-splits S`` (each
    of those one launch of the buffer's rows in S parts a chain), ``--block B`` (B minibatch steps a launch,
    default 8), ``--define NAME`` (a build macro of the steps kernel, e.g. ``SARAH_CLUSTER``; repeated for
    more), ``--noise-only`` (the XLA steps with the kernel's noise, no kernel: on any backend). The
    kernel's runs are refused off a GPU, where the sampler would run the XLA step into their folders."""
    from lapsrl_mjx import cli
    from lapsrl_mjx.agents import model_based

    own = argparse.ArgumentParser(prog="reacher_cuda run", add_help=False, allow_abbrev=False)
    own.add_argument("--full-gradient", action="store_true")
    own.add_argument("--full-splits", type=int, default=1)
    own.add_argument("--block", type=int, default=8)
    own.add_argument("--define", action="append", default=[])
    own.add_argument("--noise-only", action="store_true")
    mine, argv = own.parse_known_args(argv)
    if jax.default_backend() != "gpu" and not mine.noise_only:
        print(
            f"reacher_cuda run: error: the kernel runs on a GPU, this machine's backend is "
            f"{jax.default_backend()} (`lapsrl-mjx run` runs the XLA step here, and so does --noise-only)",
            file=sys.stderr,
        )
        return 2
    kernel_args = (
        mine.full_gradient or mine.full_splits > 1 or mine.block != own.get_default("block") or mine.define
    )
    if (
        mine.full_splits < 1
        or mine.block < 1
        or (mine.full_splits > 1 and not mine.full_gradient)
        or (mine.noise_only and kernel_args)
    ):
        print(
            "reacher_cuda run: error: --full-splits and --block take integers >= 1, --full-splits "
            "with --full-gradient, --noise-only with none of the kernel's options",
            file=sys.stderr,
        )
        return 2
    model_based.kernel_options = kernel_options(
        model_based.kernel_options,
        mine.block,
        full=mine.full_gradient,
        splits=mine.full_splits,
        defines=tuple(mine.define),
        noise_only=mine.noise_only,
    )
    return cli.main(["run", *argv])


def episode_stats(values: np.ndarray, episode: int) -> tuple[float, float, int]:
    """``(mean, standard error, seeds)`` over the seeds of ``values [seeds, episodes]`` at ``episode``
    (from 1), the seeds with a finite value."""
    if not 1 <= episode <= values.shape[1]:
        raise ValueError(f"episode {episode} outside the run's 1..{values.shape[1]}")
    x = values[:, episode - 1].astype(np.float64)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return float("nan"), float("nan"), int(x.size)
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size)), int(x.size)


def _run_metrics(run_dir: Path) -> dict[str, dict[str, np.ndarray]]:
    """The run's metrics by variant: a variant's seed-range folders (``V.seeds_A_B``) joined in seed order,
    with their seeds' numbers under ``"seed"`` (a folder without a range: seeds from 0)."""
    from lapsrl_mjx import store

    parts: dict[str, list[tuple[int, Path]]] = {}
    for folder in sorted(run_dir.iterdir()):
        if (folder / "metrics.npz").exists():
            sliced = store.parse_name(folder.name)
            name, first = (sliced[0], sliced[1]) if sliced else (folder.name, 0)
            parts.setdefault(name, []).append((first, folder))
    joined = {}
    for name, folders in parts.items():
        loaded = [(first, f, np.load(f / "metrics.npz")) for first, f in sorted(folders)]
        keys = sorted(set.intersection(*(set(m.files) for _, _, m in loaded)))
        shapes = {f.name: m[keys[0]].shape[1:] for _, f, m in loaded}
        if len(set(shapes.values())) > 1:  # a range stopped early beside a finished one
            raise ValueError(f"{name}: its seed ranges hold different episodes: {shapes}")
        seeds = np.concatenate([first + np.arange(len(m[keys[0]])) for first, _, m in loaded])
        values, counts = np.unique(seeds, return_counts=True)
        if (counts > 1).any():
            twice = int(values[counts > 1][0])
            raise ValueError(f"{name}: seed {twice} is in two of its ranges ({sorted(shapes)})")
        joined[name] = {k: np.concatenate([m[k] for _, _, m in loaded]) for k in keys}
        joined[name]["seed"] = seeds
    return joined


def paired_stats(record: np.ndarray, run: np.ndarray, seeds: np.ndarray, episode: int):
    """``(mean, standard error, seeds)`` of the run's value minus the record's at ``episode`` (from 1), seed
    by seed (the run's seed ``seeds[i]`` is its row ``i``, the record's row ``seeds[i]``; both finite): the
    same seed starts both runs from the same states, so the difference leaves the seeds' spread out."""
    d = run[:, episode - 1].astype(np.float64) - record[seeds, episode - 1].astype(np.float64)
    d = d[np.isfinite(d)]
    if d.size < 2:
        return float("nan"), float("nan"), int(d.size)
    return float(d.mean()), float(d.std(ddof=1) / math.sqrt(d.size)), int(d.size)


def welch_df(sa: float, na: int, sb: float, nb: int) -> float:
    """The Welch-Satterthwaite degrees of freedom of a difference of two means with standard errors
    ``sa``, ``sb`` from ``na``, ``nb`` values."""
    den = (sa**4 / (na - 1) if na > 1 else 0.0) + (sb**4 / (nb - 1) if nb > 1 else 0.0)
    return (sa**2 + sb**2) ** 2 / den if den > 0 else float("nan")


def _z(diff: float, se: float) -> float:
    """``diff / se``; a difference without spread (``se`` 0): 0 if none, else infinite; NaN from NaN."""
    if math.isnan(diff) or math.isnan(se):
        return float("nan")
    if se > 0:
        return diff / se
    return 0.0 if diff == 0 else math.copysign(math.inf, diff)


def compare(record: Path, run_dir: Path, episodes=EPISODES, metrics=METRICS) -> list[dict]:
    """One row per (variant, metric, episode) of the variants that the record's folder (merged results,
    ``<variant>/metrics.npz``) and the run's (whole or in seed ranges) both hold."""
    run = _run_metrics(run_dir)
    merged = {n for n in run if (record / n / "metrics.npz").exists()}
    ranged = {} if merged else _run_metrics(record)  # a record of seed ranges only (e.g. another run)
    names = sorted(merged or set(run) & set(ranged))
    if not names:
        raise ValueError(f"no variant has metrics.npz in both {record} and {run_dir}")
    rows = []
    for name in names:
        a, b = (np.load(record / name / "metrics.npz") if merged else ranged[name]), run[name]
        if not merged and not np.array_equal(a["seed"], np.arange(len(a["seed"]))):
            raise ValueError(f"{name}: the record's seed ranges do not cover seeds 0..{len(a['seed']) - 1}")
        held = len(a[METRICS[0]])
        if b["seed"].max() >= held:
            raise ValueError(f"{name}: the run has seed {b['seed'].max()}, the record seeds 0..{held - 1}")
        for metric in metrics:
            if metric not in a or metric not in b:
                raise ValueError(f"{name}: metric {metric!r} missing (has {sorted(set(a) & set(b))})")
            for episode in episodes:
                (ma, sa, na), (mb, sb, nb) = (
                    episode_stats(a[metric], episode),
                    episode_stats(b[metric], episode),
                )
                md, sd, nd = paired_stats(a[metric], b[metric], b["seed"], episode)
                rows.append(
                    {
                        "variant": name,
                        "metric": metric,
                        "episode": episode,
                        "record": [ma, sa, na],
                        "run": [mb, sb, nb],
                        "z": _z(mb - ma, math.hypot(sa, sb)),
                        "df": welch_df(sa, na, sb, nb),
                        "paired": [md, sd, nd],
                        "z_paired": _z(md, sd),
                        "df_paired": float(nd - 1) if nd > 1 else float("nan"),
                    }
                )
    return rows


def print_rows(rows: list[dict]) -> None:
    head = "| variant | metric | episode | record: mean (s.e., seeds) | run: mean (s.e., seeds) |"
    print(head + " difference / s.e. | paired difference (s.e., seeds) | paired / s.e. |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        (ma, sa, na), (mb, sb, nb), (md, sd, nd) = r["record"], r["run"], r["paired"]
        print(
            f"| {r['variant']} | {r['metric']} | {r['episode']} | {ma:.4g} ({sa:.2g}, {na}) | "
            f"{mb:.4g} ({sb:.2g}, {nb}) | {r['z']:+.2f} | {md:.4g} ({sd:.2g}, {nd}) | {r['z_paired']:+.2f} |"
        )
    for key, what in (("z", "differences of the means"), ("z_paired", "paired differences")):
        beyond = sum(abs(r[key]) > BEYOND for r in rows if not math.isnan(r[key]))
        print(
            f"{beyond} of {len(rows)} {what} beyond {BEYOND:g} standard errors (about "
            f"{expected_beyond(rows, key):.1f} expected by chance if the runs sample the same distribution)"
        )


def expected_beyond(rows: list[dict], key: str = "z") -> float:
    """How many of ``rows``' statistics ``key`` (``"z"`` or ``"z_paired"``) lie beyond ``BEYOND`` by chance
    when the runs sample the same distribution: Student's t with each row's degrees of freedom (Welch's for
    the difference of the means, seeds - 1 for the paired one)."""
    from scipy import stats

    dfs = [r["df" if key == "z" else "df_paired"] for r in rows]
    return float(sum(2 * stats.t.sf(BEYOND, df) for df in dfs if not math.isnan(df)))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["run"]:
        return run(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("run", help="lapsrl-mjx run's arguments, with the kernel in the sampler")
    cmp = sub.add_parser("compare", help="a run's statistics against a record's")
    cmp.add_argument("record", type=Path, help="the recorded sweep's folder (its variants' metrics.npz)")
    cmp.add_argument("run", type=Path, help="the other run's sweep folder")
    cmp.add_argument("--episodes", type=int, nargs="+", default=list(EPISODES))
    cmp.add_argument("--metrics", nargs="+", default=list(METRICS))
    cmp.add_argument("--out", type=Path, help="write the rows as JSON here")
    args = ap.parse_args(argv)
    try:
        rows = compare(args.record, args.run, args.episodes, args.metrics)
    except ValueError as err:
        print(f"reacher_cuda: error: {err}", file=sys.stderr)
        return 2
    print_rows(rows)
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
