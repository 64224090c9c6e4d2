"""Compare two runs of one sweep (e.g. a CPU and a GPU run, whose floats round apart), seed-episode by
seed-episode: the share of equal metric entries (``--episodes E``: of the first E episodes).

    python3 -m benchmarks.tools.compare_runs results/a/cartpole results/b/cartpole
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def compare(a: Path, b: Path, episodes: int | None = None) -> dict[str, dict[str, float]]:
    """{variant: {metric: share of equal entries}} over the variants both hold (metrics ``[seeds, ...]``)."""
    out = {}
    for va in sorted(p for p in a.iterdir() if (p / "metrics.npz").exists()):
        vb = b / va.name / "metrics.npz"
        if not vb.exists():
            continue
        with np.load(va / "metrics.npz") as za, np.load(vb) as zb:
            cut = slice(None) if episodes is None else slice(0, episodes)
            pairs = {k: (za[k][:, cut], zb[k][:, cut]) for k in za.files if k in zb.files}
            out[va.name] = {k: float(np.mean(x == y)) for k, (x, y) in pairs.items() if x.shape == y.shape}
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", type=Path, help="a results folder of one experiment (variant folders inside)")
    ap.add_argument("b", type=Path)
    ap.add_argument("--episodes", type=int, help="compare only the first EPISODES episodes of each run")
    args = ap.parse_args(argv)
    table = compare(args.a, args.b, args.episodes)
    if not table:
        raise SystemExit(f"no variant with metrics.npz in both {args.a} and {args.b}")
    metrics = sorted({k for row in table.values() for k in row})
    print("share of equal entries per metric")
    print("| variant | " + " | ".join(metrics) + " |")
    print("| --- " * (len(metrics) + 1) + "|")
    for v, row in table.items():
        print(f"| {v} | " + " | ".join(f"{row[k]:.3f}" if k in row else "-" for k in metrics) + " |")


if __name__ == "__main__":
    main()
