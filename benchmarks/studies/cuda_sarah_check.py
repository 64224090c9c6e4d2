"""The CUDA kernel (``benchmarks/kernels/cuda_sarah.py``) against its contract in XLA (``reference``) on
random inputs: relative errors of ``v`` and of the parameters' move after a block of steps, for step
counts 0 to the block, with the Reacher's model (8 -> 128 -> 128 -> 4) and minibatch cap (71 rows);
``--time C...``: the kernel alone, microseconds a step at C chains (25 launches of full blocks in one
XLA loop, the best of 5); ``--profile C...``: where a step's time goes at C chains (the ``SARAH_PROF``
build: block 0's clock cycles from one block barrier to the next, a phase each, summed over the timed
launches; its extra barriers make it a little slower than the kernel); ``--time-grad C...``: an epoch's
full gradient at C chains (5,000 rows a chain in the sampler's blocks of 500) by the kernel's full
gradient (``cuda_sarah.cuda_grad``) and by the hand-written XLA gradient, microseconds and relative
errors against the contract (``grad_reference``).

    python3 benchmarks/studies/cuda_sarah_check.py [--chains 4] [--block 8] [--time 50 200] [--profile 50]
        [--out FILE.json]
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks.kernels import cuda_sarah  # noqa: E402
from lapsrl_mjx.models import dynamics, mlp_grad  # noqa: E402

SIZES, B_CAP = (8, 128, 128, 4), 71
STAGES = [
    "load (W2 cp.async, the rest, the rows)",
    "layer 1: tanh(X W1 + b1)",
    "layer 2: tanh(H1 W2 + b2)",
    "layer 3 and dy",
    "grad W3, b3",
    "dZ2 = dy W3^T (1 - H2^2)",
    "grad W2 (H1^T dZ2), b2",
    "dZ1 product: dZ2 W2^T",
    "dZ1 write: (1 - H1^2)",
    "grad W1, b1 ([X 1]^T dZ1)",
]
PHASES = [f"theta_k: {n}" for n in STAGES] + [f"theta_k-1: {n}" for n in STAGES]
PHASES += ["update: W2", "update: W1, W3, biases"]


def random_inputs(key, chains: int, block: int, batch: int, sizes=SIZES, b_cap: int = B_CAP, scalars=None):
    """One block's inputs for ``chains`` chains (``cuda_sarah.reference``'s form, chain axis first), for
    an MLP ``sizes = (in, 128, 128, out)`` and a minibatch cap ``b_cap``; ``scalars``: each chain's
    ``(eta, noise_scale, 1/std^2, prior pull)`` (``[chains, 4]``; default one set for all)."""
    d = dynamics.num_params(tuple(sizes))
    ks = jax.random.split(key, 7)
    th0 = 0.3 * jax.random.normal(ks[0], (chains, d))
    th1 = th0 + 1e-3 * jax.random.normal(ks[1], (chains, d))
    v = 0.1 * jax.random.normal(ks[2], (chains, d))
    x = jax.random.normal(ks[3], (chains, block, b_cap, sizes[0]))
    y = jax.random.normal(ks[4], (chains, block, b_cap, sizes[-1]))
    w = jnp.broadcast_to(jnp.where(jnp.arange(b_cap) < batch, 1.0 / batch, 0.0), (chains, b_cap))
    seed = jax.random.bits(ks[5], (chains, 3), jnp.uint32)  # the noise's seed words and first step
    if scalars is None:
        scalars = jnp.broadcast_to(jnp.asarray([1e-4, 1e-3, 4.0, 0.02]), (chains, 4))
    return th0, th1, v, x, y, w, seed, scalars


def contract_errors(got, want, th0) -> dict:
    """Relative errors of a block's ``(slot 0, slot 1, v)`` against the contract's ``want`` from the
    iterate ``th0``: v's, the parameters' move's (both slots' sum less ``2 th0``) and each slot's."""
    got, want = ([np.asarray(a, np.float64) for a in out] for out in (got, want))
    th0 = np.asarray(th0, np.float64)

    def rel(a, b):
        return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-30))

    return {
        "v": rel(got[2], want[2]),
        "move": rel(got[0] + got[1] - 2 * th0, want[0] + want[1] - 2 * th0),
        "slot0": rel(got[0], want[0]),
        "slot1": rel(got[1], want[1]),
    }


def _launches(kernel, launches, rest, th0, th1, v):
    """``launches`` kernel calls in one XLA loop, the state carried."""
    return jax.lax.fori_loop(0, launches, lambda _, st: kernel(*st, *rest), (th0, th1, v))


def _time(kernel, chains: int, block: int, batch: int) -> float:
    """Microseconds a step of ``kernel`` at ``chains`` chains, full blocks (the best of 5 loops)."""
    th0, th1, v, x, y, w, seed, scalars = random_inputs(jax.random.key(1), chains, block, batch)
    counts = jnp.full((chains,), block, jnp.int32)
    launches = 25
    loop = jax.jit(functools.partial(_launches, kernel, launches, (x, y, w, seed, scalars, counts)))
    jax.block_until_ready(loop(th0, th1, v))
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        jax.block_until_ready(loop(th0, th1, v))
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / (launches * block)


def time_full_gradient(chains: int, n: int = 5000, block: int = 500, grad_fn=None) -> dict:
    """An epoch's full gradient at ``chains`` chains, ``n`` rows a chain in blocks of ``block`` (the
    sampler's): microseconds by the kernel and by the hand-written XLA gradient (the best of 5), and the
    kernel's relative error against its contract (``grad_fn``: the kernel's stand-in)."""
    ks = jax.random.split(jax.random.key(3), 3)
    d = dynamics.num_params(SIZES)
    theta = 0.3 * jax.random.normal(ks[0], (chains, d))
    x = jax.random.normal(ks[1], (chains, n // block, block, SIZES[0]))
    y = jax.random.normal(ks[2], (chains, n // block, block, SIZES[-1]))
    w, inv_var = jnp.ones((chains, block)), jnp.full((chains,), 4.0)
    manual = mlp_grad.loglik_grad_fn(SIZES, 0.5, "tanh", "default", mlp_grad.default_thin())
    grads = {
        "kernel": jax.vmap(grad_fn or cuda_sarah.cuda_grad(SIZES[0], SIZES[-1])),
        "xla": jax.vmap(lambda th, xb, yb, wb, _: manual(th[None], {"x": xb, "y": yb}, wb)[0]),
    }
    row = {"chains": chains, "n": n, "block": block}
    for name, grad in grads.items():

        def full(th, grad=grad):
            body = lambda j, g: g + grad(th, x[:, j], y[:, j], w, inv_var)  # noqa: E731
            return jax.lax.fori_loop(0, n // block, body, jnp.zeros_like(th))

        fn = jax.jit(full)
        got = jax.block_until_ready(fn(theta))
        best = float("inf")
        for _ in range(5):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(theta))
            best = min(best, time.perf_counter() - t0)
        row[f"{name}_us"] = 1e6 * best
        row[name] = got
    want = sum(
        jax.vmap(functools.partial(cuda_sarah.grad_reference, SIZES))(theta, x[:, j], y[:, j], w, inv_var)
        for j in range(n // block)
    )
    row["kernel_rel_err"] = float(jnp.linalg.norm(row.pop("kernel") - want) / jnp.linalg.norm(want))
    row["xla_rel_err"] = float(jnp.linalg.norm(row.pop("xla") - want) / jnp.linalg.norm(want))
    print(
        f"| {chains} | {row['kernel_us']:.0f} | {row['xla_us']:.0f} | {row['kernel_rel_err']:.1e} | "
        f"{row['xla_rel_err']:.1e} |",
        flush=True,
    )
    return row


def profile(chains: int, block: int, batch: int, defines: tuple[str, ...] = ()) -> dict:
    """The ``SARAH_PROF`` build at ``chains`` chains: its time a step and each phase's cycles a step."""
    rows = cuda_sarah.padded_rows(B_CAP)
    kernel = jax.jit(jax.vmap(cuda_sarah.cuda_steps(8, 4, rows, ("SARAH_PROF", *defines))))
    us = _time(kernel, chains, block, batch)
    counters = cuda_sarah.profile_counters(8, 4, rows, ("SARAH_PROF", *defines))
    steps = counters[-1]
    cycles = [c / steps for c in counters[: len(PHASES)]]
    total = sum(cycles)
    print(f"| phase ({chains} chains; {us:.1f} us a step, {total:.0f} cycles) | cycles a step | share |")
    print("| --- | --- | --- |")
    for name, cyc in zip(PHASES, cycles, strict=True):
        print(f"| {name} | {cyc:.0f} | {100 * cyc / total:.1f}% |")
    return {
        "chains": chains,
        "us_per_step": us,
        "steps": steps,
        "cycles": dict(zip(PHASES, cycles, strict=True)),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--block", type=int, default=8)
    ap.add_argument("--batch", type=int, default=50, help="rows with weight (of the cap's 71)")
    ap.add_argument(
        "--time", type=int, nargs="*", default=[], help="time the kernel alone at these chain counts"
    )
    ap.add_argument(
        "--profile", type=int, nargs="*", default=[], help="profile the phases at these chain counts"
    )
    ap.add_argument(
        "--time-grad",
        type=int,
        nargs="*",
        default=[],
        help="time an epoch's full gradient (5,000 rows in blocks of 500) at these chain counts",
    )
    ap.add_argument(
        "--define", nargs="*", default=[], help="macros for the kernel's build (NAME or NAME=VALUE)"
    )
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    inputs = random_inputs(jax.random.key(0), args.chains, args.block, args.batch)
    kernel = jax.jit(jax.vmap(cuda_sarah.cuda_steps(8, 4, cuda_sarah.padded_rows(B_CAP), tuple(args.define))))
    ref = jax.jit(jax.vmap(functools.partial(cuda_sarah.reference, SIZES)))
    print(f"{jax.devices()[0].device_kind}, jax {jax.__version__}")
    print("| steps | v rel. err | move rel. err | slot 0 | slot 1 |")
    print("| --- | --- | --- | --- | --- |")
    rows = []
    for count in sorted({0, 1, 2, args.block // 2 + 1, args.block, args.block + 3}):
        counts = jnp.full((args.chains,), count, jnp.int32)
        row = {"steps": count, **contract_errors(kernel(*inputs, counts), ref(*inputs, counts), inputs[0])}
        rows.append(row)
        print(
            f"| {count} | {row['v']:.2e} | {row['move']:.2e} | {row['slot0']:.2e} | {row['slot1']:.2e} |",
            flush=True,
        )
    timing = []
    if args.time:
        print("| chains | kernel us / step (its own launches, block of", args.block, "steps) |")
        print("| --- | --- |")
    for chains in args.time:
        us = _time(kernel, chains, args.block, args.batch)
        timing.append({"chains": chains, "us_per_step": us})
        print(f"| {chains} | {us:.1f} |", flush=True)
    profiles = [profile(chains, args.block, args.batch, tuple(args.define)) for chains in args.profile]
    if args.time_grad:
        print("| chains | full gradient: kernel (us) | XLA, by hand (us) | kernel rel. err | XLA rel. err |")
        print("| --- | --- | --- | --- | --- |")
    full = [time_full_gradient(chains) for chains in args.time_grad]
    if args.out:
        meta = {"device": jax.devices()[0].device_kind, "jax": jax.__version__, "defines": args.define}
        Path(args.out).write_text(
            json.dumps({**meta, "rows": rows, "timing": timing, "profiles": profiles, "full_gradient": full})
        )


if __name__ == "__main__":
    main()
