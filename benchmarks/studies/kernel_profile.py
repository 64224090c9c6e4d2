"""Where a SARAH-LD step on the Reacher model spends its time: the kernels of one profiled call.

Runs the chains of ``benchmarks/studies/mlp_chain.py`` (the 2x128 tanh MLP, a 7,500-row buffer with n in use)
once to compile, then once under ``jax.profiler.trace`` (``benchmarks.tools.profiling``: on a GPU the
device's kernels, on the CPU the host's XLA ops). Printed per setting: wall time per step, the share of
the call the traced kernels span, device-busy time per step, kernels per step, and the ``--top`` kernels
by time with their launches and time per step. With ``--hlo``, also what each of those kernels runs: its
HLO instruction in the compiled program, the ops fused into it and their source lines
(``benchmarks.tools.hlo_fusions``). ``--draws`` and ``--per-chain`` are ``mlp_chain.py``'s (the sweep's
step: ``--grad manual_difference --draws block --per-chain``).

    python benchmarks/studies/kernel_profile.py --chains 1 50 --n 5000 --steps 1000
    python benchmarks/studies/kernel_profile.py --chains 50 --grad manual_difference --draws block \
        --per-chain --unroll 8 --precision default --hlo
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import jax

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [HERE, os.path.dirname(os.path.dirname(HERE))]  # mlp_chain; the repo root (benchmarks)
import mlp_chain  # noqa: E402

from benchmarks.tools import hlo_fusions  # noqa: E402
from benchmarks.tools.profiling import format_profile, profile_call, summarise  # noqa: E402, F401
from lapsrl_mjx.samplers import sampler_settings  # noqa: E402

# the Pallas kernel's setting profiled: its second design at its best on an H100 (docs/performance.md);
# the CUDA kernel's: 8 steps a launch (the unroll of the sweep's loop)
PALLAS = {"block": 64, "warps": 8, "design": "memory", "rows": 32}
CUDA = {"block": 8}


def profile(
    chains: int,
    n: int,
    steps: int,
    unroll: int,
    grad_block: int,
    trace_dir: str,
    top: int,
    grad: str = "autodiff",
    precision: str = "highest",
    draws: str = "step",
    per_chain: bool = False,
    hlo: bool = False,
    full_grad: str = "own",
) -> dict:
    kernel = {"pallas": PALLAS, "cuda": CUDA}.get(grad, {})
    fn = mlp_chain.make_chains(
        steps,
        grad_block or None,
        False,
        unroll,
        grad,
        precision,
        per_chain=per_chain,
        draws=draws,
        full_grad=full_grad,
        **kernel,
    )
    data, n_in = mlp_chain.chain_inputs(mlp_chain.random_data(), n, chains, per_chain)
    keys = jax.random.split(jax.random.key(1), chains)
    compiled = fn.lower(keys, data, n_in).compile()  # one program: profiled, and read with --hlo
    jax.block_until_ready(compiled(keys, data, n_in))  # warm up
    r = profile_call(lambda: compiled(keys, data, n_in), steps, trace_dir, top)
    if hlo:
        module = hlo_fusions.parse(compiled.as_text())
        for k in r["top"]:
            k["hlo"] = hlo_fusions.describe(module, k["name"])
    return r


def print_hlo(r: dict) -> None:
    """What the top kernels of :func:`profile` (with ``hlo``) run, as a markdown table."""
    print("| kernel | us / step | what it runs (HLO: opcode, shape, fused ops; source lines) |")
    print("| --- | --- | --- |")
    for k in r["top"]:
        print(f"| {k['name'][:60]} | {k['us_per_step']:.2f} | {hlo_fusions.summary_line(k.get('hlo'))} |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--chains", type=int, nargs="+", default=[1, 50])
    ap.add_argument("--n", type=int, nargs="+", default=[5000])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--unroll", type=int, default=1)
    ap.add_argument("--grad-block", type=int, default=500, help="0: the whole capacity")
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument(
        "--grad",
        nargs="+",
        default=["autodiff"],
        choices=mlp_chain.GRADS,
        help="jax.grad, the hand-written gradient (models/mlp_grad.py), with the minibatch difference "
        "formed inside its pass, the Pallas kernel "
        f"({', '.join(f'{k} {v}' for k, v in PALLAS.items())}), or the CUDA kernel (block {CUDA['block']})",
    )
    ap.add_argument("--precision", default="highest", choices=("default", "highest"))
    ap.add_argument(
        "--draws", default="step", choices=sampler_settings.DRAWS, help="an unrolled block's draws"
    )
    ap.add_argument("--per-chain", action="store_true", help="one buffer and n per chain (as in a sweep)")
    ap.add_argument("--hlo", action="store_true", help="also what the top kernels run (their HLO)")
    ap.add_argument(
        "--full-grad", default="own", choices=("own", "manual", "cuda"), help="mlp_chain.py's --full-grad"
    )
    ap.add_argument("--trace-dir", default="/tmp/lapsrl_kernel_profile")
    ap.add_argument("--out", help="write the results as JSON here")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.top < 1 or args.unroll < 1:
        ap.error("--steps, --top and --unroll must be at least 1")
    dev = jax.devices()[0]
    print(f"SARAH-LD on a 2x{mlp_chain.HIDDEN} tanh MLP, {args.steps} steps profiled, {dev.device_kind}")
    print(
        f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}, unroll {args.unroll}, grad block {args.grad_block}"
    )
    out = []
    for grad in args.grad:
        for chains in args.chains:
            for n in args.n:
                r = profile(
                    chains,
                    n,
                    args.steps,
                    args.unroll,
                    args.grad_block,
                    args.trace_dir,
                    args.top,
                    grad,
                    args.precision,
                    args.draws,
                    args.per_chain,
                    args.hlo,
                    args.full_grad,
                )
                r.update(chains=chains, n=n, grad=grad, draws=args.draws, per_chain=args.per_chain)
                r["full_grad"] = args.full_grad
                out.append(r)
                layout = ", per chain" if args.per_chain else ""
                what = f"{grad} ({args.precision}, draws {args.draws}{layout}), {chains} chain(s), n = {n}"
                if args.full_grad != "own":
                    what += f", full gradient {args.full_grad}"
                print(format_profile(r, what))
                if args.hlo:
                    print_hlo(r)
    if args.out:
        with open(args.out, "w") as f:
            meta = {"device": dev.device_kind, "jax": jax.__version__, "steps": args.steps}
            meta.update(
                xla_flags=os.environ.get("XLA_FLAGS", ""),
                unroll=args.unroll,
                grad_block=args.grad_block,
                precision=args.precision,
            )
            json.dump({**meta, "rows": out}, f)


if __name__ == "__main__":
    main()
