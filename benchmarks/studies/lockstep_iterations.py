"""How many loop iterations a vmapped batch of SARAH-LD chains runs, against one chain's steps.

SARAH-LD is an epoch loop (a full gradient, then m - 1 minibatch steps, m = ceil(sqrt(n))) inside a
step budget. Under ``jax.vmap`` both ``lax.while_loop``s run in lock-step until every chain is done:
each epoch's inner loop lasts as long as the longest epoch of the chains still running, and the
outer loop as long as the chain with the most epochs. Chains whose n (hence m) differ therefore cost
the batch more iterations than any single chain takes. This script replays that schedule from a run's
recorded ``num_data`` and ``langevin_steps`` (no JAX needed) and prints the ratio per episode, for the
nested loops (``sampler_loop = "nested"``) and for the flat loop (``sampler_loop = "flat"``: one
iteration per step, plus a full-gradient sub-iteration at every step where some chain starts an epoch).

    python benchmarks/studies/lockstep_iterations.py results/cartpole/lapsrl_100n/metrics.npz
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def ceil_sqrt(n: int) -> int:
    return max(1, math.isqrt(max(n - 1, 0)) + 1) if n > 0 else 1


def lockstep_iterations(num_data: np.ndarray, steps: np.ndarray) -> int:
    """Loop iterations (full-gradient steps plus inner steps) of the vmapped batch for one call."""
    m = np.array([ceil_sqrt(int(x)) for x in num_data])
    total = steps.astype(np.int64)
    k = np.zeros_like(total)
    iterations = 0
    while (k < total).any():
        active = k < total
        end = np.minimum(k + m, total)
        k = np.where(active, k + 1, k)  # the epoch's full-gradient step
        iterations += 1 + int(np.max(np.where(active, end - k, 0)))  # inner loop: the longest epoch
        k = np.where(active, end, k)
    return iterations


def flat_iterations(num_data: np.ndarray, steps: np.ndarray) -> tuple[int, int]:
    """(steps, full-gradient sub-iterations) of the vmapped flat loop for one call."""
    m = np.array([ceil_sqrt(int(x)) for x in num_data])
    total = steps.astype(np.int64)
    horizon = int(total.max()) if total.size else 0
    k = np.arange(horizon)[:, None]
    starts = ((k % m[None]) == 0) & (k < total[None])
    return horizon, int(starts.any(axis=1).sum())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("metrics", help="a variant's metrics.npz with num_data and langevin_steps")
    ap.add_argument("--episodes", type=int, nargs="*", help="episodes to list (default: about ten)")
    args = ap.parse_args(argv)
    with np.load(args.metrics) as z:
        num_data, steps = z["num_data"], z["langevin_steps"]
    seeds, episodes = num_data.shape
    listed = args.episodes or sorted({int(e) for e in np.linspace(0, episodes - 1, 10)})
    ratios, flat_share = [], []
    print(f"{seeds} seeds; ratio = batch iterations / max steps of one chain")
    print(
        "| episode | n (min-max) | m (min-max) | steps (max) | nested: batch iterations | ratio "
        "| flat: steps + full-gradient sub-iterations | full gradients per step (one chain's) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for e in range(episodes):
        it = lockstep_iterations(num_data[:, e], steps[:, e])
        ratio = it / max(int(steps[:, e].max()), 1)
        ratios.append(ratio)
        flat, fulls = flat_iterations(num_data[:, e], steps[:, e])
        flat_share.append(fulls / max(flat, 1))
        if e in listed:
            n = num_data[:, e]
            lo, hi = ceil_sqrt(int(n.min())), ceil_sqrt(int(n.max()))
            print(
                f"| {e} | {n.min()}-{n.max()} | {lo}-{hi} | {steps[:, e].max()} | {it} | {ratio:.2f} "
                f"| {flat} + {fulls} | {fulls / max(flat, 1):.2f} ({1 / hi:.2f}-{1 / lo:.2f}) |"
            )
    print(f"mean ratio over {episodes} episodes (nested): {np.mean(ratios):.2f}")
    print(f"mean full-gradient sub-iterations per step (flat): {np.mean(flat_share):.2f}")


if __name__ == "__main__":
    main()
