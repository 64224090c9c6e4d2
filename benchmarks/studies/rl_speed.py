"""Training env-steps/s of the Reacher TD3 / PPO baselines for several seed counts (one compiled chunk).

For each seed count the runner runs two chunks of ``--chunk`` iterations (no checkpoints); the
second, compiled and warm, is timed. Prints and writes (``--out``) the wall time of the chunk, env steps
per seed and aggregate training env-steps/s, and each seed count's wall time over the first one's.

    python3 benchmarks/studies/rl_speed.py sweeps/reacher_td3.toml --seeds 1 50 --chunk 20 \\
        --set learning_starts=0
"""

from __future__ import annotations

import argparse
import json
import sys

import jax

from lapsrl_mjx import experiments, runner, sweeps


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sweep")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 50])
    p.add_argument("--chunk", type=int, default=20, help="iterations in the timed chunk")
    p.add_argument("--set", action="append", default=[], help="KEY=VALUE override (as lapsrl-mjx run)")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    sw = sweeps.load(args.sweep, [*args.set, f"episodes={2 * args.chunk}"])
    name, cfg = next(iter(sw.variants.items()))
    exp = experiments.get(sw.experiment)
    steps_per_iteration = cfg.num_steps if hasattr(cfg, "num_steps") else 50
    rows = []
    for seeds in args.seeds:
        res = runner.run_variant(
            exp, cfg, seeds=seeds, base_seed=0, episodes=2 * args.chunk, chunk=args.chunk, ckpt_dir=None
        )
        wall = res.chunk_times_s[-1]
        steps = args.chunk * steps_per_iteration
        row = {
            "seeds": seeds,
            "chunk_s": wall,
            "compile_s": res.compile_time_s,
            "env_steps_per_seed": steps,
            "env_steps_per_s": seeds * steps / wall,
            "per_seed_env_steps_per_s": steps / wall,
            "wall_over_first": wall / rows[0]["chunk_s"] if rows else 1.0,
        }
        rows.append(row)
        print(
            f"{sw.experiment}/{name} seeds={seeds}: {args.chunk} iterations ({steps} env steps per seed) in "
            f"{wall:.2f} s (compile {res.compile_time_s:.1f} s): {row['env_steps_per_s']:,.0f} env steps/s "
            f"aggregate, wall time {row['wall_over_first']:.2f}x the first seed count's",
            flush=True,
        )
    if args.out:
        record = {
            "sweep": args.sweep,
            "overrides": args.set,
            "chunk": args.chunk,
            "device": str(jax.devices()[0]),
        }
        with open(args.out, "w") as f:
            json.dump({**record, "device_kind": jax.devices()[0].device_kind, "rows": rows}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
