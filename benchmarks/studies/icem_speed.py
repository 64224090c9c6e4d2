"""iCEM planning time per env step in the true MJX Reacher dynamics, for 1 and many seeds.

For each seed count S: ``jit(vmap(run))`` over S seeds, where ``run`` resets Reacher and does
``--steps`` MPC steps (iCEM plan in ``env.dynamics`` + one ``env.step``) under ``lax.scan``, exactly
as the oracle experiment does. The first call (trace + compile) is timed separately; the best of
``--repeats`` timed calls, each ended with ``block_until_ready``, divided by ``--steps`` gives the
time per env step (all S seeds advance one step in that time). ``dyn evals/s`` counts the dynamics
calls iCEM makes (``iterations * (population + reused) * horizon`` per seed and step, padding
included).

Examples:
    # CPU, small (a few minutes, mostly compile)
    python benchmarks/studies/icem_speed.py --seeds 1 2 --steps 2 --horizon 10 --iterations 3 --population 16
    # GPU, the oracle sweep's settings (8 iterations, 48 sequences, 5 elites, horizon 20)
    python benchmarks/studies/icem_speed.py --seeds 1 50 --steps 10 --out results/icem_speed_gpu.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time

import jax
import numpy as np

from lapsrl_mjx.envs.reacher import Reacher
from lapsrl_mjx.experiments import reacher_oracle
from lapsrl_mjx.planners import icem


def bench(env: Reacher, cfg: icem.ICEMConfig, seeds: int, steps: int, repeats: int) -> dict:
    params = env.default_params()

    def reward(s, a, s_next):
        return env.reward(s, a, s_next, params)

    def run(key):
        k_reset, k_plan = jax.random.split(key)
        state, _ = env.reset(k_reset, params)

        def step(carry, k):
            s, planner = carry
            action, planner, info = icem.plan(k, planner, s, env.dynamics, reward, cfg)
            out = env.step(s, action, params)
            return (out.state, planner), (out.reward, info["planned_return"])

        _, (rewards, planned) = jax.lax.scan(step, (state, icem.init(cfg)), jax.random.split(k_plan, steps))
        return rewards.sum(), planned.mean()

    fn = jax.jit(jax.vmap(run))
    keys = jax.random.split(jax.random.key(0), seeds)
    t0 = time.perf_counter()
    compiled = fn.lower(keys).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for i in range(repeats + 1):  # the first execution may still warm up (allocations)
        k = jax.random.split(jax.random.key(i + 1), seeds)
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(k))
        times.append(time.perf_counter() - t0)
    best = min(times[1:]) if repeats > 0 else times[0]
    per_step = best / steps
    return {
        "seeds": seeds,
        "steps": steps,
        "compile_s": compile_s,
        "best_s": best,
        "times_s": times,
        "s_per_env_step": per_step,
        "dyn_evals_per_s": seeds * cfg.evaluations_per_step / per_step,
    }


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 50], help="seed counts to time")
    p.add_argument("--steps", type=int, default=10, help="MPC steps per timed call")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--horizon", type=int, default=20, help="the oracle sweep's horizon")
    p.add_argument("--iterations", type=int, default=8)
    p.add_argument("--population", type=int, default=48)
    p.add_argument("--elites", type=int, default=5)
    p.add_argument("--beta", type=float, default=2.0)
    p.add_argument("--solver-iterations", type=int, default=None, help="override the env's opt.iterations")
    p.add_argument("--ls-iterations", type=int, default=None, help="override the env's opt.ls_iterations")
    p.add_argument(
        "--jacobian", choices=["dense", "sparse"], default="dense", help="MJX's mass-matrix layout (Reacher)"
    )
    p.add_argument("--out", default=None, help="write the rows and the machine as JSON here")
    args = p.parse_args(argv)

    env_kwargs = {"jacobian": args.jacobian}
    if args.solver_iterations is not None:
        env_kwargs["solver_iterations"] = args.solver_iterations
    if args.ls_iterations is not None:
        env_kwargs["ls_iterations"] = args.ls_iterations
    env = Reacher(**env_kwargs)
    # the oracle sweep's planner settings (init_std, gamma, keep_fraction, alpha), with the sizes above
    cfg = dataclasses.replace(
        reacher_oracle.Config().planner,
        horizon=args.horizon,
        iterations=args.iterations,
        population=args.population,
        elites=args.elites,
        beta=args.beta,
    ).config()
    device = jax.devices()[0]
    machine = {
        "backend": jax.default_backend(),
        "device": getattr(device, "device_kind", str(device)),
        "jax": jax.__version__,
        "host": platform.node(),
        "cpu": platform.processor() or platform.machine(),
        "solver": {
            "iterations": int(env.mj_model.opt.iterations),
            "ls_iterations": int(env.mj_model.opt.ls_iterations),
            "jacobian": args.jacobian,
        },
        "icem": {
            "horizon": cfg.horizon,
            "iterations": cfg.iterations,
            "population": cfg.population,
            "elites": cfg.num_elites,
            "population_sizes": cfg.population_sizes,
            "dyn_evals_per_step_per_seed": cfg.evaluations_per_step,
        },
    }
    print(f"# iCEM in MJX Reacher on {machine['backend']} ({machine['device']}), jax {machine['jax']}")
    print(f"# {machine['icem']}, solver {machine['solver']}")
    print(f"{'seeds':>6} {'compile s':>10} {'s / env step':>13} {'dyn evals/s':>12}")
    rows = []
    for s in args.seeds:
        r = bench(env, cfg, s, args.steps, args.repeats)
        rows.append(r)
        print(
            f"{s:>6} {r['compile_s']:>10.1f} {r['s_per_env_step']:>13.4f} {r['dyn_evals_per_s']:>12.3g}",
            flush=True,
        )
    if args.out:
        import os

        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            json.dump(
                {"machine": machine, "rows": rows}, f, indent=2, default=lambda o: np.asarray(o).tolist()
            )
    return rows


if __name__ == "__main__":
    main()
