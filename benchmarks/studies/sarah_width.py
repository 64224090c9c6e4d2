"""What widening a vmapped SARAH-LD batch costs, by the form of the per-datum log-likelihood.

Every chain has the same n, steps and epoch length here, so the vmapped loops run in step (no
lock-step excess, see ``lockstep_iterations.py``): the ratio of S chains to one chain is the cost of
the width alone. Three likelihoods of two means (the bandit's model, ``theta`` of shape [2]):

* ``gather``: ``theta[arm]`` with the arm a datum field, the bandit experiment's original form; its
  gradient is a scatter-add into ``theta``.
* ``onehot``: ``theta @ one_hot(arm)``, the same value (``x * 0 = 0`` and ``a + 0 = a`` exactly for
  finite floats) with a dense gradient.
* ``static``: ``theta[0]`` only (no per-datum index): the floor of what one step costs.

    python benchmarks/studies/sarah_width.py --seeds 1 10 50 200 --n 1000 --steps 20000 --out width.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx.samplers import sarah_ld

FORMS = {
    "gather": lambda theta, x: theta[x["arm"]],
    "onehot": lambda theta, x: theta @ jax.nn.one_hot(x["arm"], 2, dtype=theta.dtype),
    "static": lambda theta, x: theta[0],
}


def make_sampler(form: str, steps: int):
    mean = FORMS[form]

    def log_likelihood(theta, x):
        z = (x["reward"] - mean(theta, x)) / 0.5
        return -0.5 * z * z

    def log_prior(theta):
        return -0.5 * jnp.sum(theta * theta)

    def one(key, data, n, init):
        theta, info = sarah_ld.sample(
            key, log_likelihood, log_prior, data, n, init, step_size=1e-4, num_steps=steps, max_steps=steps
        )
        return theta, info.grad_evals

    return jax.jit(jax.vmap(one, in_axes=(0, 0, None, 0)))


def time_form(form: str, seeds: int, n: int, capacity: int, steps: int, repeats: int) -> dict:
    rng = np.random.default_rng(0)
    data = {
        "arm": jnp.asarray(np.tile(rng.integers(0, 2, capacity, dtype=np.int32), (seeds, 1))),
        "reward": jnp.asarray(np.tile(rng.normal(0.05, 0.5, capacity).astype(np.float32), (seeds, 1))),
    }
    keys = jax.random.split(jax.random.key(0), seeds)
    init = jnp.zeros((seeds, 2), jnp.float32)
    fn = make_sampler(form, steps)
    t0 = time.perf_counter()
    jax.block_until_ready(fn(keys, data, n, init))
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(keys, data, n, init))
        times.append(time.perf_counter() - t0)
    return {"form": form, "seeds": seeds, "seconds": statistics.median(times), "compile_s": compile_s}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--forms", nargs="+", default=list(FORMS), choices=list(FORMS))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 10, 50, 200])
    ap.add_argument("--n", type=int, default=1000, help="valid rows (the bandit at episode 50)")
    ap.add_argument("--capacity", type=int, default=2000, help="buffer rows (the bandit's 100 x 20)")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", help="write the rows as JSON here")
    args = ap.parse_args(argv)
    dev = jax.devices()[0]
    print(f"SARAH-LD width: n={args.n}, capacity={args.capacity}, {args.steps} steps, on {dev.device_kind}")
    print("| form | seeds | seconds | ratio to 1 seed | us / step |")
    print("| --- | --- | --- | --- | --- |")
    rows = []
    seeds = sorted(set(args.seeds) | {1})  # one chain first: the ratios' base
    for form in args.forms:
        base = None
        for s in seeds:
            r = time_form(form, s, args.n, args.capacity, args.steps, args.repeats)
            base = base or r["seconds"]
            r["ratio"] = r["seconds"] / base
            rows.append(r)
            us = 1e6 * r["seconds"] / args.steps
            print(f"| {form} | {s} | {r['seconds']:.3f} | {r['ratio']:.2f} | {us:.1f} |", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(
                {"device": dev.device_kind, "jax": jax.__version__, "args": vars(args), "rows": rows},
                f,
                indent=2,
            )


if __name__ == "__main__":
    main()
