"""``python3 -m benchmarks.tools.bench_profile``: ``benchmarks/tools/bench.py`` with each program's kernels.

Takes ``python3 -m benchmarks.tools.bench``'s arguments and ``--profile TOP``: each vmapped and group program
runs one more chunk under ``jax.profiler.trace`` (``benchmarks/tools/profiling.py``), and its kernels per
Langevin step (per chunk for exact agents), the time the device is busy and the ``TOP`` largest kernels are
printed after the bench's table (and kept under ``profile`` in each row of ``--out``).

    python3 -m benchmarks.tools.bench_profile sweeps/cartpole.toml --seeds 1,50 --profile 10
"""

from __future__ import annotations

import argparse
import sys
import tempfile

from benchmarks.tools import bench, profiling


def main(argv: list[str] | None = None) -> int:
    extra = argparse.ArgumentParser(add_help=False)
    extra.add_argument("--profile", type=int, default=10, metavar="TOP", help="kernels listed per program")
    own, rest = extra.parse_known_args(sys.argv[1:] if argv is None else argv)
    if own.profile < 1:
        raise SystemExit(f"--profile: expected a number of kernels of at least 1, got {own.profile}")
    args = bench.parser().parse_args(rest)
    trace_dir = tempfile.mkdtemp(prefix="lapsrl_bench_trace_")
    profiled = []

    def on_program(row, fn, carry):  # one more chunk profiled, per Langevin step where there are any
        steps = row["max_steps"] or 1
        row["profile"] = profiling.profile_call(lambda: fn(carry), steps, trace_dir, own.profile)
        profiled.append(row)

    code = bench.run(args, on_program=on_program)
    for r in profiled:
        per = "Langevin step" if r.get("max_steps") else "chunk"
        print(profiling.format_profile(r["profile"], f"{r['mode']}, {r['seeds']} seeds, per {per}"))
    return code


if __name__ == "__main__":
    sys.exit(main())
