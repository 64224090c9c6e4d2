"""Microseconds per SARAH-LD step on the Reacher model's size: a 2x128 tanh MLP (8 inputs, 6 outputs,
about 18,000 parameters), a buffer of 7,500 rows with n in use, 1 and 50 vmapped chains.

Every chain has the same n, so the vmapped loops run in step. Compared: full gradients over the
whole capacity (``--grad-block 0``, one masked sum, the reference) against blocks of ``--grad-block``
rows over the ``ceil(n / block)`` blocks that hold data; the minibatch difference's two gradients one
after the other (``--fused 0``) or as one batch of two, then subtracted (``--fused 1``); the epoch
loop's ``--unroll`` (minibatch steps per loop iteration); and the likelihood's gradient by ``jax.grad``
(``--grad autodiff``) against the hand-written one of ``models/mlp_grad.py`` (``--grad manual``: both
minibatch gradients in one pass over the stacked pair, the thin layers as multiply-and-reduce;
``--grad manual_difference``: their difference formed inside that pass, the sampler's
``sampler.kernel = "manual_difference"``), whose layers, like jax.grad's, run at ``--precision``
(``models/mlp.PRECISIONS``: ``highest`` float32, ``default`` XLA's choice, ``tf32`` TF32 tensor cores),
the CUDA kernel of ``benchmarks/kernels/cuda_sarah.py`` (``--grad cuda``: ``--block`` minibatch steps of
every chain per launch, the XLA step's rows and its own Philox noise, so its checksum is that of XLA
rows run with ``--noise cuda``, the kernel's noise in XLA, up to the products' rounding) and the Pallas
kernel of ``benchmarks/kernels/pallas_sarah.py`` (``--grad pallas``: up to ``--block`` minibatch steps
of a chain per launch, its own counter-based noise, so its checksum differs from the XLA rows' unless
those run with ``--noise counter``, the kernel's noise in XLA).
The epochs' full gradients are the ``--grad``'s own (jax.grad's for ``autodiff``, ``pallas`` and
``cuda``) unless ``--full-grad manual`` gives them the hand-written one, the sweep's under a kernel's
minibatch steps, or ``--full-grad cuda`` the CUDA kernel's (``cuda_sarah.full_gradient``).
``--fused 1``, ``--grad manual`` and ``--grad pallas`` are not the package sampler's settings: built
here from ``sarah_ld.sample``'s arguments. ``--draws`` says when an unrolled block of minibatch steps
draws its rows and noise (``sampler_settings.DRAWS``: step by step, or the block's rows and noise at
once: the same chains, fewer launches).
With ``--per-chain`` every chain has its own copy of the buffer and its own n (all equal), as the seeds
of an experiment's vmapped episode have them: the loops' trip counts and the minibatch's gathers are
then batched, as there. A step is timed as (wall time of ``--steps`` steps) / steps, after a
compile-and-warm-up call; the median of ``--repeats``. The data are random (the cost does not depend on
their values). The "checksum" column (the sum over chains of the first parameter array's sum) tells
whether two settings (an unroll, a command-buffer flag in ``XLA_FLAGS``) ran the same chains.

    python benchmarks/studies/mlp_chain.py --chains 1 50 --n 500 5000 --steps 2000 --grad-block 0 500
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repo root: benchmarks.kernels
from benchmarks.kernels import pallas_sarah  # noqa: E402
from lapsrl_mjx.models import mlp, mlp_grad, priors  # noqa: E402
from lapsrl_mjx.samplers import sampler_settings, sarah_ld  # noqa: E402

IN, OUT, HIDDEN, CAPACITY = 8, 6, 128, 7500
GRADS = ("autodiff", "manual", "manual_difference", "pallas", "cuda")


def make_chains(
    steps: int,
    grad_block: int | None,
    fused: bool,
    unroll: int = 1,
    grad: str = "autodiff",
    precision: str = "highest",
    thin: int | None = None,
    block: int = 32,
    noise: str = "default",
    warps: int = 8,
    design: str = "carries",
    rows: int = 32,
    per_chain: bool = False,
    draws: str = "step",
    full_grad: str = "own",
    full_splits: int = 1,
    defines: tuple[str, ...] = (),
):
    like = mlp.init(jax.random.key(0), (IN, HIDDEN, HIDDEN, OUT))
    sizes = (IN, HIDDEN, HIDDEN, OUT)

    def log_likelihood(theta, x):
        mean = mlp.apply(theta, x["x"], precision=precision)
        return jnp.sum(priors.normal_log_density(x["y"], mean, 0.5))

    manual = (
        mlp_grad.loglik_grad_fn(sizes, 0.5, "tanh", precision, thin)
        if grad in ("manual", "manual_difference")
        else None
    )
    if full_grad == "manual" and manual is None:  # the sweep's full gradient under a kernel's steps
        full_thin = mlp_grad.default_thin() if thin is None or thin < 0 else thin
        manual = mlp_grad.loglik_grad_fn(sizes, 0.5, "tanh", precision, full_thin)
    if grad == "manual_difference":
        difference = mlp_grad.loglik_grad_fn(sizes, 0.5, "tanh", precision, thin, signs=(1.0, -1.0))
    elif grad == "manual":
        difference = pair_difference(manual)
    elif fused:
        difference = pair_difference(autodiff_pair(log_likelihood, like))
    else:
        difference = None
    target = pallas_sarah.MLPTarget(sizes, "tanh", 0.5, 0.1)
    kernel = (
        pallas_sarah.sample_options(
            target, block=block, precision=precision, num_warps=warps, design=design, rows=rows
        )
        if grad == "pallas"
        else {}
    )
    # the CUDA kernel's rows are the XLA step's; its noise is XLA's with --noise cuda
    if "cuda" in (grad, noise, full_grad):
        from benchmarks.kernels import cuda_sarah

        if grad == "cuda":
            kernel = cuda_sarah.sample_options(target, block=block, defines=defines)
    if noise == "counter" and not kernel:
        kernel = {"noise": pallas_sarah.counter_noise}
    if noise == "cuda" and not kernel:
        kernel = {"noise": cuda_sarah.noise(target)}
    if full_grad == "cuda":  # the epochs' full gradients in the CUDA kernel too
        manual = cuda_sarah.full_gradient(target, splits=full_splits)

    def log_prior(theta):
        return priors.log_prior(priors.Gaussian(0.0, 0.1), theta)

    def one(key, data, n):
        theta, info = sarah_ld.sample(
            key,
            log_likelihood,
            log_prior,
            data,
            n,
            like,
            step_size=1e-6,
            num_steps=steps,
            max_steps=steps,
            grad_block=grad_block,
            loglik_grad=manual,
            loglik_grad_difference=difference,
            unroll=unroll,
            draws=draws,
            **kernel,
        )
        return jax.tree.leaves(theta)[0].sum(), info.num_steps

    return jax.jit(jax.vmap(one, in_axes=(0, 0, 0) if per_chain else (0, None, None)))


def chain_inputs(data: dict, n: int, chains: int, per_chain: bool) -> tuple[dict, jax.Array | int]:
    """``(data, n)`` as :func:`make_chains`'s program takes them: shared, or one copy per chain."""
    if not per_chain:
        return data, n
    copies = jax.tree.map(lambda x: jnp.broadcast_to(x, (chains, *x.shape)).copy(), data)
    return copies, jnp.full((chains,), n, jnp.int32)


def pair_difference(grads):
    """``sarah_ld.sample``'s ``loglik_grad_difference`` from a gradient at a stack of points
    (``grads(flats [2, d], rows, weights) -> [2, d]``): both points' gradients in one evaluation, then
    their difference."""

    def fn(flats, rows, weights):
        g = grads(flats, rows, weights)
        return g[0] - g[1]

    return fn


def autodiff_pair(log_likelihood, like):
    """``jax.grad`` of ``sum_r weights_r log_likelihood(theta, rows_r)`` at a stack of flat points, as a
    batch (``jax.vmap`` over the points)."""
    unravel = ravel_pytree(like)[1]

    def loglik_sum(flat, rows, weights):
        theta = unravel(flat)
        return jnp.sum(weights * jax.vmap(lambda r: log_likelihood(theta, r))(rows))

    return jax.vmap(jax.grad(loglik_sum), in_axes=(0, None, None))


# the package sampler's sampler.kernel of a --grad (the others are this benchmark's own)
KERNEL_OF_GRAD = {"autodiff": "xla", "manual_difference": "manual_difference"}


def fastest_sets(rows: list[dict], chains: int) -> list[str]:
    """The ``--set`` overrides of ``benchmarks.tools.bench`` for the fastest timed row at ``chains`` chains of
    a gradient the sampler offers (:data:`KERNEL_OF_GRAD`): ``sampler.kernel``, ``model.precision`` and
    ``sampler.draws`` (rows of ``--out``'s JSON)."""
    timed = [
        r
        for r in rows
        if r.get("chains") == chains and r.get("us_per_step") is not None and r.get("grad") in KERNEL_OF_GRAD
    ]
    if not timed:
        raise ValueError(f"no timed row at {chains} chains")
    best = min(timed, key=lambda r: r["us_per_step"])
    sets = {
        "sampler.kernel": KERNEL_OF_GRAD[best["grad"]],
        "model.precision": best["precision"],
        "sampler.draws": best.get("draws", "step"),
    }
    return [f"{k}={v}" for k, v in sets.items()]


def random_data(seed: int = 0) -> dict:
    """A full buffer of random rows (a step's cost does not depend on the values)."""
    rng = np.random.default_rng(seed)
    return {
        "x": jnp.asarray(rng.normal(size=(CAPACITY, IN)), jnp.float32),
        "y": jnp.asarray(rng.normal(size=(CAPACITY, OUT)), jnp.float32),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--chains", type=int, nargs="+", default=[1, 50])
    ap.add_argument("--n", type=int, nargs="+", default=[500, 5000])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--grad-block", type=int, nargs="+", default=[0, 500], help="0: the whole capacity")
    ap.add_argument(
        "--fused", type=int, nargs="+", default=[0, 1], help="minibatch gradients: apart (0), one batch (1)"
    )
    ap.add_argument("--unroll", type=int, nargs="+", default=[1], help="the nested loop's unroll (1: none)")
    ap.add_argument("--grad", nargs="+", default=["autodiff"], choices=GRADS)
    ap.add_argument(
        "--precision",
        nargs="+",
        default=["default"],
        choices=tuple(mlp.PRECISIONS),
        help="of the matrix products (models/mlp.PRECISIONS; the Pallas kernel takes default and highest)",
    )
    ap.add_argument(
        "--thin",
        type=int,
        nargs="+",
        default=[-1],
        help="the manual gradient's multiply-and-reduce width (0: none; -1: the backend's default)",
    )
    ap.add_argument(
        "--block", type=int, nargs="+", default=[32], help="the Pallas and CUDA kernels' steps per launch"
    )
    ap.add_argument("--warps", type=int, nargs="+", default=[8], help="the Pallas kernel's Triton warps")
    ap.add_argument(
        "--design",
        nargs="+",
        default=["carries"],
        choices=pallas_sarah.DESIGNS,
        help="the Pallas kernel's (benchmarks/kernels/pallas_sarah.py): the chain as carries, or in memory",
    )
    ap.add_argument("--rows", type=int, nargs="+", default=[32], help="design memory: rows per chunk")
    ap.add_argument(
        "--noise",
        default="default",
        choices=("default", "counter", "cuda"),
        help="XLA rows' noise (counter: the Pallas kernel's, cuda: the CUDA kernel's)",
    )
    ap.add_argument(
        "--per-chain",
        action="store_true",
        help="every chain its own buffer and n (an experiment's layout: batched loops and gathers)",
    )
    ap.add_argument(
        "--draws",
        nargs="+",
        default=["step"],
        choices=sampler_settings.DRAWS,
        help="an unrolled block's minibatch rows and noise: by step, or by block",
    )
    ap.add_argument(
        "--full-grad",
        default="own",
        choices=("own", "manual", "cuda"),
        help="the epochs' full gradients: the --grad's own (jax.grad's for autodiff, pallas and cuda), the "
        "hand-written one (the sweep's under the sampler's manual_difference), or the CUDA kernel's",
    )
    ap.add_argument(
        "--full-splits",
        type=int,
        default=1,
        help="--full-grad cuda: a chain's rows in this many thread blocks",
    )
    ap.add_argument(
        "--define",
        nargs="*",
        default=[],
        help="--grad cuda: macros for the steps kernel's build (NAME or NAME=VALUE, e.g. SARAH_TILE2)",
    )
    ap.add_argument(
        "--fastest-of",
        metavar="JSON",
        help="print the bench overrides of the fastest row of an earlier --out at the first --chains; exit",
    )
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", help="write the rows as JSON here")
    args = ap.parse_args(argv)
    if args.fastest_of:
        with open(args.fastest_of) as f:
            print(" ".join(f"--set {x}" for x in fastest_sets(json.load(f)["rows"], args.chains[0])))
        return
    data = random_data()
    dev = jax.devices()[0]
    print(f"SARAH-LD on a 2x{HIDDEN} tanh MLP, capacity {CAPACITY}, {args.steps} steps, {dev.device_kind}")
    print(f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    print("| unroll | draws | grad block | fused difference | gradient | chains | n | us / step | checksum |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    rows = []
    grads = [
        (g, p, t)
        for g in args.grad
        for p in args.precision
        for t in {
            "manual": args.thin,
            "manual_difference": args.thin,
            "cuda": args.block,
            "pallas": [
                (b, w, d, r)
                for b in args.block
                for w in args.warps
                for d in args.design
                for r in (args.rows if d == "memory" else [0])
            ],
        }.get(g, [-1])
    ]
    configs = [
        (u, dr, b, f, g)
        for u in args.unroll
        for dr in args.draws
        for b in args.grad_block
        for f in args.fused
        for g in grads
        if f == 0 or g[0] == "autodiff"
    ]
    for unroll, draws, block, fused, (grad, precision, thin) in configs:
        if grad == "pallas":
            thin, (kblock, warps, design, krows) = -1, thin
        elif grad == "cuda":
            thin, kblock, warps, design, krows = -1, thin, 0, "", 0
        else:
            thin, kblock, warps, design, krows = (mlp_grad.default_thin() if thin < 0 else thin), 0, 0, "", 0
        fn = make_chains(
            args.steps,
            block or None,
            bool(fused),
            unroll,
            grad,
            precision,
            thin,
            kblock or 32,
            args.noise,
            warps or 8,
            design or "carries",
            krows or 32,
            args.per_chain,
            draws,
            args.full_grad,
            args.full_splits,
            tuple(args.define),
        )
        for chains in args.chains:
            keys = jax.random.split(jax.random.key(1), chains)
            for n_rows in args.n:
                chain_data, n = chain_inputs(data, n_rows, chains, args.per_chain)
                try:
                    # compile (once per chain count), warm up
                    first, _ = jax.block_until_ready(fn(keys, chain_data, n))
                    checksum = float(np.asarray(first, np.float64).sum())
                    times = []
                    for _ in range(args.repeats):
                        t0 = time.perf_counter()
                        jax.block_until_ready(fn(keys, chain_data, n))
                        times.append(time.perf_counter() - t0)
                except Exception as err:  # a kernel the card's compiler refuses: say so, go on with the rest
                    first_line = (str(err).strip().splitlines() or [type(err).__name__])[0][:300]
                    print(
                        f"| {grad} ({precision}, block {kblock}, warps {warps}, {design}) | "
                        f"{chains} chains | failed: "
                        f"{type(err).__name__}: {first_line} |",
                        flush=True,
                    )
                    rows.append(
                        {
                            "grad": grad,
                            "precision": precision,
                            "block": kblock,
                            "warps": warps,
                            "design": design,
                            "rows": krows,
                            "chains": chains,
                            "n": n_rows,
                            "error": f"{type(err).__name__}: {first_line}",
                        }
                    )
                    continue
                us = 1e6 * statistics.median(times) / args.steps
                row = {
                    "unroll": unroll,
                    "draws": draws,
                    "grad_block": block,
                    "fused": fused,
                    "grad": grad,
                    "precision": precision,
                    "thin": thin,
                    "block": kblock,
                    "warps": warps,
                    "design": design,
                    "rows": krows,
                    "noise": {"pallas": "counter", "cuda": "cuda"}.get(grad, args.noise),
                    "chains": chains,
                    "n": n_rows,
                    "per_chain": args.per_chain,
                    "full_grad": args.full_grad,
                    "full_splits": args.full_splits,
                    "defines": args.define,
                }
                row["us_per_step"] = us
                row["checksum"] = checksum
                rows.append(row)
                blk = block or "capacity"
                gname = {
                    "autodiff": f"autodiff ({precision})",
                    "manual": f"manual ({precision}, thin {thin})",
                    "manual_difference": f"manual difference ({precision}, thin {thin})",
                    "cuda": f"cuda (tf32, block {kblock})",
                    "pallas": f"pallas ({precision}, block {kblock}, warps {warps}, {design}"
                    + (f", rows {krows})" if design == "memory" else ")"),
                }[grad] + (", per chain" if args.per_chain else "")
                if args.full_grad != "own":
                    gname += f", full gradient {args.full_grad}"
                if args.full_grad == "cuda" and args.full_splits > 1:
                    gname += f" in {args.full_splits} parts"
                if grad == "cuda" and args.define:
                    gname += ", -D" + " -D".join(args.define)
                cells = [unroll, draws, blk, bool(fused), gname, chains, n_rows]
                cells += [f"{us:.1f}", f"{checksum:.9g}"]
                print("| " + " | ".join(map(str, cells)) + " |", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            meta = {
                "device": dev.device_kind,
                "jax": jax.__version__,
                "steps": args.steps,
                "xla_flags": os.environ.get("XLA_FLAGS", ""),
            }
            json.dump({**meta, "rows": rows}, f)


if __name__ == "__main__":
    main()
