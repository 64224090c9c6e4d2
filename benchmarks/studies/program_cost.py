"""What one chunk program of an experiment costs before it runs: tracing and lowering, compiling, and
one call, at the experiment's ``TINY`` settings (those of its contract test) for 2 seeds.

Each of ``--repeats`` rounds builds the program anew, as a run did before the runner kept its compiled
programs: from the second round on XLA's persistent compilation cache (a fresh folder per call of this
script) answers the compile, so what remains is the tracing and lowering the runner's kept programs
save a second run in the same process.

Example:
    python3 benchmarks/studies/program_cost.py --experiments reacher_oracle reacher --repeats 2
    python3 benchmarks/studies/program_cost.py --experiments reacher_oracle --repeats 1 --jacobian dense
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="program_cost_"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")

import jax  # noqa: E402

from lapsrl_mjx import experiments, runner, settings  # noqa: E402


def tiny_config(name: str):
    exp, tiny = experiments.get(name), experiments.tiny(name)
    if not isinstance(tiny, dict):
        raise SystemExit(f"experiment {name!r} has no TINY settings")
    return exp, settings.build(exp.config, tiny)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--experiments", nargs="+", default=["reacher_oracle"], choices=experiments.names())
    ap.add_argument("--repeats", type=int, default=2, help="rounds per experiment (at least 1)")
    ap.add_argument(
        "--jacobian",
        choices=("dense", "sparse"),
        help="the MJX Reacher's mass-matrix layout (default: the experiments', reacher_common.JACOBIAN)",
    )
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    if args.jacobian:
        from lapsrl_mjx.experiments import reacher_common

        reacher_common.JACOBIAN = args.jacobian  # read when the env is first built, below
        print(f"MJX Reacher mass matrix: {args.jacobian}")
    print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}")
    print("| experiment | round | trace and lower (s) | compile (s) | one chunk (s) |")
    print("| --- | --- | --- | --- | --- |")
    keys = jax.random.split(jax.random.key(0), 2)
    for name in args.experiments:
        exp, cfg = tiny_config(name)
        carry = jax.block_until_ready(jax.jit(runner.init_function(exp, cfg))(keys))
        for r in range(args.repeats):
            t0 = time.perf_counter()
            lowered = jax.jit(runner.chunk_function(exp, cfg, 1)).lower(carry)
            t1 = time.perf_counter()
            compiled = lowered.compile()
            t2 = time.perf_counter()
            jax.block_until_ready(compiled(carry))
            t3 = time.perf_counter()
            print(f"| {name} | {r + 1} | {t1 - t0:.1f} | {t2 - t1:.1f} | {t3 - t2:.1f} |", flush=True)


if __name__ == "__main__":
    main()
