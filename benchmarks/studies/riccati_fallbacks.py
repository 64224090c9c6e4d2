"""Were the Cartpole's zero-action fallbacks solvable models? Each fallback's sample, checked by scipy.

Runs one variant of ``sweeps/cartpole.toml`` as the runner does (seed ``i``'s key ``fold_in(key(seed),
i)``, ``vmap`` over seeds, ``--chunk`` episodes a compiled ``lax.scan``; ``--stop-after`` runs only the
first episodes, with the sweep's buffer and epoch length) and keeps every episode's sampled model
``(A, B)`` and key. The run plans with ``--solver`` (a copy of ``planners/riccati.py``, e.g. the old one
from ``git show main:lapsrl_mjx/planners/riccati.py``; default: the package's own). For every episode
that fell back to the zero action it prints:

* whether scipy (float64) finds a stabilising DARE solution (``scipy_gain``), by ``cond(P)``;
* whether the package's ``solve_dare`` certifies the model (jitted, vmapped over the fallbacks), and
  whether it does so for three copies with every entry moved by up to 2 ulps too (a decision that holds
  whatever another CPU's rounding);
* how many the run's solver rejected on its residual bound alone (re-solved with ``residual_tol=inf``);
* the episodes replayed from their own initial states (the episode's env key) with the package's gain
  where it certifies and with scipy's gain: their lengths and solves against the zero action's.

``--compare`` checks the run's metrics against a recorded ``metrics.npz`` of the same variant (bit for
bit, and the first episode where each seed differs). ``--out`` writes one row per fallback, with its model.

    git show main:lapsrl_mjx/planners/riccati.py > /tmp/riccati_main.py
    python benchmarks/studies/riccati_fallbacks.py --variant psrl --seeds 50 --episodes 100 \\
        --solver /tmp/riccati_main.py --compare docs/results/paper/cartpole/psrl/metrics.npz
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import time

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from lapsrl_mjx import sweeps
from lapsrl_mjx.experiments import cartpole as cp
from lapsrl_mjx.planners import riccati


def load_solver(path: str | None):
    """The module at ``path`` (a copy of ``planners/riccati.py``), else the package's."""
    if path is None:
        return riccati
    spec = importlib.util.spec_from_file_location("riccati_under_test", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run(cfg: cp.Config, seeds: int, base_seed: int, episodes: int, chunk: int):
    """Every episode's metrics ``[seeds, episodes]``, sampled model ``{"A", "B"}`` ``[seeds, episodes,
    ...]`` and the key data of the carry's key before it (the episode splits it into plan and env keys)."""
    carry = jax.jit(jax.vmap(lambda i: cp.init(jax.random.fold_in(jax.random.key(base_seed), i), cfg)))(
        jnp.arange(seeds)
    )

    def one_episode(c, _):
        key = jax.random.key_data(c.key)
        c, m = jax.vmap(lambda x: cp.episode(x, cfg))(c)
        return c, (m, c.theta, key)

    chunk_fn = jax.jit(lambda c: jax.lax.scan(one_episode, c, None, length=chunk))
    parts, t0 = [], time.perf_counter()
    for i in range(episodes // chunk):
        carry, out = chunk_fn(carry)
        parts.append(jax.device_get(out))
        print(f"  {(i + 1) * chunk}/{episodes} episodes, {time.perf_counter() - t0:.1f} s", flush=True)
    return jax.tree.map(lambda *x: np.swapaxes(np.concatenate(x), 0, 1), *parts)


def scipy_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> dict:
    """scipy's float64 answer for one model: whether it has a stabilising solution (``solve_discrete_are``
    succeeds, ``P > 0``, relative residual < 1e-8 in ``dare_residual``'s normalisation, ``rho(A - BK) <
    1``), ``cond(P)``, the closed-loop radius and ``K``."""
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        return {"solvable": False, "cond": float("nan"), "rho": float("nan"), "K": None}
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    A_cl = A - B @ K
    res = np.abs(Q + K.T @ R @ K + A_cl.T @ P @ A_cl - P).max()
    absK, absA = np.abs(K), np.abs(A_cl)
    size = (np.abs(Q) + absK.T @ np.abs(R) @ absK + absA.T @ np.abs(P) @ absA + np.abs(P)).max()
    rho = float(np.abs(np.linalg.eigvals(A_cl)).max())
    ok = bool(np.all(np.isfinite(P)) and res < 1e-8 * size and rho < 1.0 and np.linalg.eigvalsh(P).min() > 0)
    return {"solvable": ok, "cond": float(np.linalg.cond(P)), "rho": rho, "K": K}


def replay(cfg: cp.Config, keys: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lengths and solved flags of the episodes whose carry keys are ``keys`` ``[k, ...]``, played with
    the gains ``K`` ``[k, 1, 4]`` instead (the same initial states: the episode's own env key)."""

    def one(key_data, K):
        _, _, k_env = jax.random.split(jax.random.wrap_key_data(key_data), 3)
        _, alive, terminated = cp.rollout(k_env, K, cfg)
        length = jnp.sum(alive.astype(jnp.int32))
        return length, (length == cfg.horizon) & ~terminated

    length, solved = jax.jit(jax.vmap(one))(jnp.asarray(keys), jnp.asarray(K, jnp.float32))
    return np.asarray(length), np.asarray(solved)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", default="sweeps/cartpole.toml")
    ap.add_argument("--variant", default="psrl")
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument(
        "--stop-after",
        type=int,
        help="run only this many of the episodes (the buffer and SARAH's epoch length stay the sweep's)",
    )
    ap.add_argument("--chunk", type=int, default=5)
    ap.add_argument("--set", action="append", default=[], help="KEY=VALUE overrides of the sweep")
    ap.add_argument("--solver", help="a riccati.py to plan with (default: the package's)")
    ap.add_argument("--compare", help="a recorded metrics.npz of the same variant")
    ap.add_argument("--out", help="write the per-fallback rows (with the models) as JSON here")
    args = ap.parse_args(argv)

    sw = sweeps.load(args.sweep, [f"episodes={args.episodes}", *args.set], only=[args.variant])
    cfg = sw.variants[args.variant]
    solver = load_solver(args.solver)
    cp.riccati = solver  # the experiment's plan() and rollout() call the module through this name
    try:
        metrics, thetas, keys = run(cfg, args.seeds, sw.seed, args.stop_after or args.episodes, args.chunk)
    finally:
        cp.riccati = riccati
    planner = args.solver or "lapsrl_mjx.planners.riccati"
    print(
        f"jax {jax.__version__} on {jax.devices()[0].device_kind}; {args.variant}, {args.seeds} seeds x "
        f"{args.stop_after or args.episodes} of {args.episodes} episodes, planned with {planner}"
    )
    if args.compare:
        compare(metrics, args.compare)

    costs = cfg.cost()
    Q, R = (np.asarray(x, np.float64) for x in costs)
    seed_idx, ep_idx = np.nonzero(metrics["fallback"])
    A, B = thetas["A"][seed_idx, ep_idx], thetas["B"][seed_idx, ep_idx]
    if not len(A):
        print("no fallback episodes")
        return 0
    # the package's solver on each fallback's model, and on three copies moved by up to 2 ulps
    solve = jax.jit(jax.vmap(lambda a, b: riccati.solve_dare(a, b, *costs)))
    P_now, K_now, ok_now = (np.asarray(x) for x in solve(A, B))
    res_now = np.asarray(jax.vmap(lambda a, b, p: riccati.dare_residual(a, b, *costs, p))(A, B, P_now))
    rng = np.random.default_rng(0)
    nudged = [
        np.asarray(solve(*(x * (1 + rng.integers(-2, 3, x.shape) * 2.0**-23) for x in (A, B)))[2])
        for _ in range(3)
    ]
    ok_robust = ok_now & np.all(nudged, axis=0)
    # the run's solver returns P = 0 on a fallback: re-solved with no residual bound it certifies where that
    # bound was the only test that failed; then its own dare_residual of that P
    loose = jax.jit(jax.vmap(lambda a, b: solver.solve_dare(a, b, *costs, residual_tol=np.inf)))
    P_loose, _, ok_loose = loose(A, B)
    res_run = np.asarray(jax.vmap(lambda a, b, p: solver.dare_residual(a, b, *costs, p))(A, B, P_loose))
    ref = [scipy_gain(a.astype(np.float64), b.astype(np.float64), Q, R) for a, b in zip(A, B, strict=True)]
    solvable = np.array([r["solvable"] for r in ref])
    K_ref = np.stack([r["K"] if r["solvable"] else np.zeros((1, 4)) for r in ref])
    ep_keys = keys[seed_idx, ep_idx]
    len_zero, _ = replay(cfg, ep_keys, np.zeros_like(K_now))
    len_now, solved_now = replay(cfg, ep_keys, K_now)
    len_ref, solved_ref = replay(cfg, ep_keys, K_ref)
    length = metrics["length"][seed_idx, ep_idx]
    assert np.array_equal(len_zero, length), "the replay with K = 0 must give the run's own lengths"

    n_fb, n_solv, n_cert = len(A), int(solvable.sum()), int(ok_now.sum())
    print(
        f"fallback episodes: {n_fb} of {metrics['fallback'].size} (episodes 1-50: "
        f"{int((ep_idx < 50).sum())}, 51-100: {int((ep_idx >= 50).sum())}); scipy finds a stabilising "
        f"solution for {n_solv}; the "
        f"package's solve_dare certifies {n_cert} ({int((ok_now & solvable).sum())} of the solvable), "
        f"{int(ok_robust.sum())} also when nudged; the run's solver failed only its residual bound on "
        f"{int(np.sum(ok_loose))}"
    )
    cond = np.array([r["cond"] for r in ref])
    print("  | cond(P) | fallbacks | scipy solvable | certified now | also when nudged |")
    print("  | --- | --- | --- | --- | --- |")
    for lo, hi in [(0, 1e5), (1e5, 1e6), (1e6, 1e7), (1e7, 1e8), (1e8, np.inf)]:
        m = (cond >= lo) & (cond < hi)
        counts = [int(x.sum()) for x in (m, m & solvable, m & ok_now, m & ok_robust)]
        print(f"  | {lo:.0e}-{hi:.0e} | " + " | ".join(map(str, counts)) + " |")
    if n_cert:
        print(f"  largest residual (dare_residual) of the certified: {res_now[ok_now].max():.2e}")

    def mean(x):
        return f"{x.mean():.1f}" if x.size else "-"

    print(
        f"  replayed from the same initial states: zero action (as run) mean length {mean(length)}, "
        f"solved 0; the {n_cert} certified with the package's K: {mean(len_now[ok_now])} (zero action "
        f"{mean(length[ok_now])}), solved {int(solved_now[ok_now].sum())}; the {n_solv} solvable with "
        f"scipy's K: {mean(len_ref[solvable])} (zero action {mean(length[solvable])}), solved "
        f"{int(solved_ref[solvable].sum())}"
    )
    rows = [
        {
            "seed": int(s_),
            "episode": int(e_) + 1,
            "solvable": bool(solvable[j]),
            "cond": float(cond[j]),
            "rho": ref[j]["rho"],
            "run_only_residual_failed": bool(ok_loose[j]),
            "run_residual": float(res_run[j]) if bool(ok_loose[j]) else None,
            "certified_now": bool(ok_now[j]),
            "certified_nudged": bool(ok_robust[j]),
            "residual_now": float(res_now[j]) if bool(ok_now[j]) else None,
            "length": int(length[j]),
            "length_now": int(len_now[j]),
            "length_scipy": int(len_ref[j]),
            "A": A[j].tolist(),
            "B": B[j].tolist(),
        }
        for j, (s_, e_) in enumerate(zip(seed_idx, ep_idx, strict=True))
    ]
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


def compare(metrics: dict, path: str) -> None:
    """Print whether ``metrics`` equal the recorded ``metrics.npz`` at ``path`` and where seeds part."""
    rec = np.load(path)
    s, e = metrics["length"].shape
    keys = sorted(set(rec.files) & set(metrics))
    same = {k: np.array_equal(metrics[k], rec[k][:s, :e], equal_nan=True) for k in keys}
    print(f"  against {path}: bit-identical {[k for k in keys if same[k]]}")
    print(f"  differ: {[k for k in keys if not same[k]]}")
    first = [int(np.argmax(d)) + 1 if d.any() else None for d in metrics["length"] != rec["length"][:s, :e]]
    print(f"  seeds identical in length: {sum(f is None for f in first)} of {s}; first differing episode:")
    print(f"  {first}")
    print(f"  fallbacks: run {int(metrics['fallback'].sum())}, {path} {int(rec['fallback'][:s, :e].sum())}")


if __name__ == "__main__":
    raise SystemExit(main())
