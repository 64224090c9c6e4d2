"""Per-episode table of a run: the mean and standard error over seeds of chosen metrics, at chosen episodes.

Reads a variant's ``metrics.npz`` ``(seeds, episodes, ...)``, or its seed slices' (``V.seeds_A_B/``) in
seed order, read as one run of their seeds; a TD3 or PPO file as its per-episode ``return``. Episodes are
numbered from 1. ``--block B`` averages each seed over the B episodes ending at each column first.
``--oracle-mean M`` adds the regret ``M - return``; ``--oracle-run`` (the oracle sweep's ``metrics.npz``
on the same seeds, so the same initial states) the same-state regret. ``--minus OTHER.npz`` (a run of the
same seeds) makes each row the paired difference, per seed before the mean. ``--seeds N`` keeps the first
N seeds.

    python -m lapsrl_mjx.tools.episode_table results/reacher/learns_sqrt_branch_4n/metrics.npz \
        --metrics return train_nll model_error --episodes 1 2 5 10 20 --oracle-mean -3.443
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from lapsrl_mjx.experiments.reacher_rl import per_episode
from lapsrl_mjx.slices import concatenated, runs_text
from lapsrl_mjx.stats import mean_se
from lapsrl_mjx.store import parse_name


def by_episode(metrics: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The metrics per episode: an iteration-layout file (TD3, PPO) as its ``return [seeds, episodes]``."""
    if "return" not in metrics and {"episode_return", "episode_done"} <= metrics.keys():
        return {"return": per_episode(metrics)}
    return metrics


def first_seed(path: Path) -> int:
    """The first seed a metrics file holds: ``A`` for a seed slice's (its folder ``V.seeds_A_B``), else 0."""
    parsed = parse_name(Path(path).parent.name)
    return 0 if parsed is None else parsed[1]


def joined(paths: list[Path], load) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """One run's metrics and the seed of each row: one file as ``load`` reads it, or seed slices in order."""
    if len(paths) == 1:
        metrics, first = load(paths[0]), first_seed(paths[0])
        return metrics, np.arange(first, first + seed_count(metrics))
    parsed = [parse_name(path.parent.name) if path.name == "metrics.npz" else None for path in paths]
    if None in parsed:
        raise SystemExit(
            f"{paths[parsed.index(None)]}: several files must be seed slices, V.seeds_A_B/metrics.npz"
        )
    if len({v for v, _, _ in parsed}) > 1:
        raise SystemExit(f"slices of different variants: {sorted({v for v, _, _ in parsed})}")
    for (_, _, b), path, (_, a, _) in zip(parsed, paths[1:], parsed[1:], strict=False):
        if a < b:
            raise SystemExit(
                f"{path} starts at seed {a}; the slice before it stops at {b - 1} (slices go in seed order)"
            )
    try:
        metrics = by_episode(concatenated([path.parent for path in paths]))
    except ValueError as err:
        raise SystemExit(str(err)) from None
    ids = np.concatenate([np.arange(a, b) for _, a, b in parsed])
    have = seed_count(metrics)
    if have != len(ids):
        raise SystemExit(f"the slices hold {have} seeds, not the {len(ids)} of seeds {runs_text(ids)}")
    return metrics, ids


def aligned(metrics: dict[str, np.ndarray], start: int, ids: np.ndarray, what) -> dict:
    """Seeds ``ids`` of a run whose first seed is ``start``."""
    have = seed_count(metrics)
    rows = np.asarray(ids) - start
    if rows.min() < 0 or rows.max() >= have:
        raise SystemExit(f"{what} holds seeds {start}-{start + have - 1}; the table's are {runs_text(ids)}")
    return {k: v[rows] for k, v in metrics.items()}


def seed_count(metrics: dict[str, np.ndarray]) -> int:
    """Seeds in the file: the first axis of its arrays."""
    return int(next(iter(metrics.values())).shape[0])


def episodes_done(metrics: dict[str, np.ndarray]) -> int:
    """Episodes in the file (a run stopped by ``--time-limit`` saves those it completed)."""
    return int(next(iter(metrics.values())).shape[1])


def episode_table(
    metrics: dict[str, np.ndarray],
    names: list[str],
    episodes: list[int],
    oracle_mean: float | None = None,
    block: int = 1,
    oracle_run: np.ndarray | None = None,
) -> list[tuple[str, list[tuple[float, float]]]]:
    """[(row name, [(mean, s.e.) per column])] over seeds (:func:`lapsrl_mjx.stats.mean_se`'s): column e
    (1-based) is episode e, or each seed's mean over episodes e - block + 1 .. e."""
    rows = []
    cols = [slice(max(e - block, 0), e) for e in episodes]
    values = {}
    for name in names:
        if name not in metrics:
            raise SystemExit(f"no metric {name!r}; the file holds {sorted(metrics)}")
        values[name] = np.asarray(metrics[name], dtype=np.float64)
        if values[name].ndim != 2:
            raise SystemExit(f"metric {name!r} has shape {values[name].shape}, not (seeds, episodes)")
    if oracle_mean is not None:
        values["regret vs oracle mean"] = oracle_mean - np.asarray(metrics["return"], dtype=np.float64)
    if oracle_run is not None:
        ret = np.asarray(metrics["return"], dtype=np.float64)
        ref = np.asarray(oracle_run, dtype=np.float64)
        if ref.shape[0] != ret.shape[0] or ref.shape[1] < max(episodes):
            raise SystemExit(
                f"the oracle run has {ref.shape[0]} seeds x {ref.shape[1]} episodes; the table needs "
                f"{ret.shape[0]} seeds x {max(episodes)} episodes"
            )
        common = min(ref.shape[1], ret.shape[1])  # columns past max(episodes) are never read
        values["regret vs oracle, same state"] = ref[:, :common] - ret[:, :common]
    for name, v in values.items():
        mean, se = mean_se(np.stack([v[:, c].mean(axis=1) for c in cols], axis=1))
        rows.append((name, [(float(m), float(e)) for m, e in zip(mean, se, strict=True)]))
    return rows


def paired_difference(
    metrics: dict[str, np.ndarray], other: dict[str, np.ndarray], names: list[str]
) -> dict[str, np.ndarray]:
    """``metrics[name] - other[name]`` per seed and episode (the episodes both hold; the same seeds)."""
    out = {}
    for name in names:
        if name not in metrics or name not in other:
            raise SystemExit(f"no metric {name!r} in both files")
        a, b = np.asarray(metrics[name], np.float64), np.asarray(other[name], np.float64)
        if a.ndim != 2 or b.ndim != 2 or a.shape[0] != b.shape[0]:
            raise SystemExit(f"metric {name!r}: shapes {a.shape} and {b.shape} do not pair seed by seed")
        e = min(a.shape[1], b.shape[1])
        out[name] = a[:, :e] - b[:, :e]
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "metrics", type=Path, nargs="+", help="a variant's metrics.npz, or its seed slices' in order"
    )
    ap.add_argument(
        "--metrics", dest="names", nargs="+", default=["return"], help="metrics of shape (seeds, episodes)"
    )
    ap.add_argument(
        "--episodes", nargs="+", type=int, help="1-based episodes (default: every 10th and the last)"
    )
    ap.add_argument("--oracle-mean", type=float, help="add regret = this minus the episode return")
    ap.add_argument("--oracle-run", type=Path, help="the oracle's metrics.npz on the same initial states")
    ap.add_argument("--block", type=int, default=1, help="average over the BLOCK episodes ending at a column")
    ap.add_argument("--minus", type=Path, help="another run's metrics.npz: rows are paired differences")
    ap.add_argument("--seeds", type=int, help="keep the first SEEDS seeds")
    args = ap.parse_args(argv)
    if args.minus is not None and (args.oracle_mean is not None or args.oracle_run is not None):
        raise SystemExit("--minus gives differences of two runs: it takes no oracle reference")

    def load(path):
        with np.load(path) as z:
            return by_episode({k: z[k] for k in z.files})

    metrics, ids = joined(args.metrics, load)
    if args.seeds is not None:
        have = seed_count(metrics)
        if not 1 <= args.seeds <= have:
            raise SystemExit(f"--seeds {args.seeds}: the run holds {have} seeds")
        metrics, ids = {k: v[: args.seeds] for k, v in metrics.items()}, ids[: args.seeds]

    def paired(path):
        return aligned(load(path), first_seed(path), ids, path)

    if args.minus is not None:
        metrics = paired_difference(metrics, paired(args.minus), args.names)
    done = episodes_done(metrics)
    if done == 0:
        raise SystemExit(f"{' + '.join(map(str, args.metrics))}: no completed episode")
    episodes = args.episodes or sorted({1, *range(10, done + 1, 10), done})
    bad = [e for e in episodes if not 1 <= e <= done]
    if bad:
        raise SystemExit(f"episodes {bad} outside 1-{done}, the episodes in the file")
    if args.block < 1:
        raise SystemExit(f"--block must be at least 1, not {args.block}")
    run = " + ".join(map(str, args.metrics))
    what = f"{run} minus {args.minus}" if args.minus is not None else run
    whole = ids[0] == 0 and ids[-1] == len(ids) - 1
    seed_text = f"{len(ids)} seeds" if whole else f"{len(ids)} seeds ({runs_text(ids)})"
    print(f"{what}: {seed_text}, {done} episodes completed; mean (s.e.) over seeds\n")
    head = [
        f"episode {e}" if args.block == 1 else f"episodes {max(e - args.block, 0) + 1}-{e}" for e in episodes
    ]
    print("| metric | " + " | ".join(head) + " |")
    print("| --- |" + " --- |" * len(episodes))
    oracle_run = None if args.oracle_run is None else paired(args.oracle_run)["return"]
    for name, cells in episode_table(metrics, args.names, episodes, args.oracle_mean, args.block, oracle_run):
        print(f"| {name} | " + " | ".join(f"{m:.4g} ({s:.2g})" for m, s in cells) + " |")


if __name__ == "__main__":
    main()
