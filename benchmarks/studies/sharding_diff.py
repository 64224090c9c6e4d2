"""How far a sharded run is from a one-device run, per metric (CPU forced host devices or GPUs).

    XLA_FLAGS=--xla_force_host_platform_device_count=4 \\
        python benchmarks/studies/sharding_diff.py --seeds 3 4 50

For each seed count it runs every variant of the sweep on one device and on all devices and prints,
per metric, whether the arrays are bit-identical and the largest absolute difference.
"""

from __future__ import annotations

import argparse

import jax
import numpy as np

from lapsrl_mjx import experiments, runner, sweeps


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sweep", default="sweeps/bandit.toml")
    p.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 50])
    p.add_argument("--set", action="append", default=["episodes=4", "max_steps=300"])
    args = p.parse_args(argv)
    sw = sweeps.load(args.sweep, args.set)
    exp = experiments.get(sw.experiment)
    dev = f"{len(jax.devices())} x {jax.devices()[0].device_kind}"
    print(f"{dev}, jax {jax.__version__}, {sw.name}, {args.set}")
    print("| variant | seeds | metric | bit-identical | max abs diff |")
    print("| --- | --- | --- | --- | --- |")
    for seeds in args.seeds:
        for name, cfg in sw.variants.items():
            kw = dict(seeds=seeds, base_seed=sw.seed, episodes=sw.episodes, chunk=sw.chunk, ckpt_dir=None)
            one = runner.run_variant(exp, cfg, devices=jax.devices()[:1], **kw).metrics
            many = runner.run_variant(exp, cfg, **kw).metrics
            for k in one:
                same = np.array_equal(one[k], many[k])
                diff = float(np.max(np.abs(one[k].astype(np.float64) - many[k].astype(np.float64))))
                print(f"| {name} | {seeds} | {k} | {same} | {diff:.3g} |")


if __name__ == "__main__":
    main()
