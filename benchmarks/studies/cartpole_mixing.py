"""Does the Cartpole's SARAH-LD chain reach its posterior? Whitened distance from the exact BLR posterior.

The data: ``--episodes`` exact-PSRL episodes of one seed of the Cartpole experiment (``--seed``), with
the settings of ``sweeps/cartpole.toml`` (its ``psrl`` and ``lapsrl_100n`` variants). On those data,
``--chains`` independent LaPSRL samples (Algorithm 2's sampling step, the experiment's own
``agents.lapsrl.langevin_sample`` from a fresh N(0, 1) start) per setting ``ALPHA_PER_N:MAX_STEPS``;
for each the mean over chains of z2 = (theta - m)' Lambda (theta - m), the squared Mahalanobis distance
from the exact posterior N(m, Lambda^-1) (``posterior_z2``; 20 for exact draws, d = 20), and, as the
control, the same for ``--chains`` exact draws. Also printed: n, the posterior precision's eigenvalue
range (against the LSI constant alpha the schedule assumes), and each setting's step size and steps.

    python benchmarks/studies/cartpole_mixing.py --episodes 10 --chains 64 \\
        --settings 100:20000 100:190000 1:100000
"""

from __future__ import annotations

import argparse
import json
import sys

import jax
import numpy as np

from lapsrl_mjx import settings, sweeps
from lapsrl_mjx.agents import lapsrl
from lapsrl_mjx.experiments import cartpole as cp
from lapsrl_mjx.models import lqr
from lapsrl_mjx.posteriors import blr


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", default="sweeps/cartpole.toml")
    ap.add_argument("--episodes", type=int, default=10, help="exact-PSRL episodes that make the data")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chains", type=int, default=64)
    ap.add_argument(
        "--settings",
        nargs="+",
        default=["100:20000", "100:120000", "1:100000"],
        help="ALPHA_PER_N:MAX_STEPS per setting",
    )
    ap.add_argument(
        "--epoch-length",
        default="sqrt_n",
        choices=["sqrt_n", "sqrt_capacity"],
        help="SARAH's m: the paper's ceil(sqrt(n)) (default; every chain here has the same n) or the sweep's",
    )
    ap.add_argument("--out", help="write the rows as JSON here")
    args = ap.parse_args(argv)

    sets = [f"episodes={args.episodes}", f"chunk={args.episodes}", f"epoch_length={args.epoch_length}"]
    sw = sweeps.load(args.sweep, sets, only=["psrl", "lapsrl_100n"])
    psrl, base = sw.variants["psrl"], sw.variants["lapsrl_100n"]
    carry = cp.init(jax.random.key(args.seed), psrl)
    step = jax.jit(lambda c: cp.episode(c, psrl))
    for _ in range(args.episodes):  # the data (outside any episode: one compiled episode, called E times)
        carry, _ = step(carry)
    data, n = carry.data, int(carry.data.count)
    post = cp.exact_posterior(data, psrl)
    eig = np.linalg.eigvalsh(np.asarray(post.precision_chol @ post.precision_chol.T, np.float64))
    print(
        f"data: {args.episodes} PSRL episodes, n = {n} transitions; posterior precision eigenvalues "
        f"{eig.min():.3g} ... {eig.max():.3g}"
    )
    keys = jax.random.split(jax.random.key(args.seed + 1), args.chains)

    def z2(theta):
        return cp.posterior_z2(theta, post)

    exact = jax.vmap(lambda k: z2(blr.split(blr.sample(k, post), lqr.STATE_DIM)))(keys)
    rows = [
        {
            "setting": "exact draws",
            "z2_mean": float(exact.mean()),
            "z2_se": float(exact.std(ddof=1) / np.sqrt(args.chains)),
        }
    ]
    for s in args.settings:
        a, m = s.split(":")
        cfg = settings.update(base, alpha_per_n=float(a), max_steps=int(m))

        def one(k, cfg=cfg):
            theta, info = lapsrl.langevin_sample(
                k,
                carry.theta,
                data,
                carry.episode + 1,
                cfg,
                lambda th, x: lqr.log_likelihood(th, x, cfg.likelihood_std),
            )
            return z2(theta), info

        z, info = jax.jit(jax.vmap(one))(keys)
        rows.append(
            {
                "setting": f"alpha = {a} n, cap {m}",
                "z2_mean": float(z.mean()),
                "z2_se": float(z.std(ddof=1) / np.sqrt(args.chains)),
                "alpha": float(a) * n,
                "step_size": float(info["step_size"][0]),
                "steps": int(info["langevin_steps"][0]),
                "requested_steps": float(info["requested_steps"][0]),
            }
        )
    print("| setting | mean z2 (20 for exact draws) | s.e. | alpha | step size | steps (requested) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for r in rows:
        extra = (
            f"{r['alpha']:.4g} | {r['step_size']:.3g} | {r['steps']} ({r['requested_steps']:.3g})"
            if "alpha" in r
            else " | | "
        )
        print(f"| {r['setting']} | {r['z2_mean']:.1f} | {r['z2_se']:.1f} | {extra} |")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(
                {"n": n, "eig_min": float(eig.min()), "eig_max": float(eig.max()), "rows": rows}, f, indent=2
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
