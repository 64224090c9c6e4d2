"""Env-step speed of the MJX Reacher (lapsrl_mjx.envs.reacher) against C MuJoCo.

MJX: ``jit(lax.scan(vmap(env.step)))`` over ``--steps`` env steps for each batch size; the first
call (compile) is excluded; the best of ``--repeats`` timed calls is reported, each ended with
``block_until_ready``. C MuJoCo: a single env stepped in a Python loop (``mj_step(nstep=2)`` per
env step) and ``mujoco.rollout`` over a batch on ``--threads`` threads. One env step is two
physics steps (frame_skip 2) everywhere.

Examples:
    # CPU dev box, small batches
    python benchmarks/studies/reacher_speed.py --batch-sizes 1 50 --steps 50 --out /tmp/reacher_cpu.json
    # GPU (the issue's sizes)
    python benchmarks/studies/reacher_speed.py --batch-sizes 1 50 2400 24000 \\
        --steps 200 --out reacher_gpu.json
    # the kernels of an env step (benchmarks/tools/profiling.py's summary: device-busy time, kernels per step)
    python benchmarks/studies/reacher_speed.py --batch-sizes 50 2400 --steps 50 --profile --no-mujoco
    # MJX's dense mass matrix (library Cholesky calls) against its sparse one (element-wise LDL)
    python benchmarks/studies/reacher_speed.py --batch-sizes 50 2400 --jacobian dense sparse --no-mujoco
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import jax
import mujoco
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))  # repo root
from benchmarks.tools import profiling  # noqa: E402
from lapsrl_mjx.envs.reacher import FRAME_SKIP, Reacher  # noqa: E402


def bench_mjx(env: Reacher, batch: int, steps: int, repeats: int, profile: dict | None = None) -> dict:
    """Time ``steps`` env steps of ``batch`` envs; with ``profile`` (``{"trace_dir", "top"}``) also
    profile one more call's kernels (``profiling.profile_call``, under the key ``profile``)."""
    params = env.default_params()

    @jax.jit
    def run(key):
        k_reset, k_act = jax.random.split(key)
        states, _ = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, batch), params)
        actions = jax.random.uniform(k_act, (steps, batch, env.action_dim), minval=-1, maxval=1)

        def body(states, action):
            out = jax.vmap(env.step, in_axes=(0, 0, None))(states, action, params)
            return out.state, out.reward.sum()

        states, rewards = jax.lax.scan(body, states, actions)
        return states.qpos, rewards.sum()

    key = jax.random.key(0)
    t0 = time.perf_counter()
    jax.block_until_ready(run(key))
    compile_s = time.perf_counter() - t0
    times = []
    for i in range(repeats):
        k = jax.random.fold_in(key, i + 1)
        t0 = time.perf_counter()
        jax.block_until_ready(run(k))
        times.append(time.perf_counter() - t0)
    best = min(times)
    row = {
        "backend": f"mjx-{jax.default_backend()}",
        "batch": batch,
        "steps": steps,
        "seconds": best,
        "compile_and_first_run_s": compile_s,
        "env_steps_per_s": batch * steps / best,
        "ms_per_batched_step": 1e3 * best / steps,
    }
    if profile is not None:
        k = jax.random.fold_in(key, repeats + 1)
        row["profile"] = profiling.profile_call(lambda: run(k), steps, profile["trace_dir"], profile["top"])
    return row


def bench_mujoco_loop(model: mujoco.MjModel, steps: int, repeats: int) -> dict:
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, model.nu))
    times = []
    for _ in range(repeats):
        mujoco.mj_resetData(model, data)
        t0 = time.perf_counter()
        for a in actions:
            data.ctrl[:] = a
            mujoco.mj_step(model, data, nstep=FRAME_SKIP)
        times.append(time.perf_counter() - t0)
    best = min(times)
    return {
        "backend": "mujoco-c-loop",
        "batch": 1,
        "steps": steps,
        "seconds": best,
        "env_steps_per_s": steps / best,
        "ms_per_batched_step": 1e3 * best / steps,
    }


def bench_mujoco_rollout(model: mujoco.MjModel, batch: int, steps: int, repeats: int, threads: int) -> dict:
    from mujoco import rollout

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(model)
    state0 = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)
    init = np.tile(state0, (batch, 1))
    ctrl = np.random.default_rng(0).uniform(-1, 1, (batch, steps, 1, model.nu))
    ctrl = np.repeat(ctrl, FRAME_SKIP, axis=2).reshape(batch, steps * FRAME_SKIP, model.nu)
    datas = [mujoco.MjData(model) for _ in range(threads)]
    times = []
    for _ in range(repeats + 1):  # first call warms the thread pool, not timed
        t0 = time.perf_counter()
        rollout.rollout(model, datas, init, ctrl, persistent_pool=threads > 1)
        times.append(time.perf_counter() - t0)
    best = min(times[1:])
    return {
        "backend": f"mujoco-rollout-{threads}thr",
        "batch": batch,
        "steps": steps,
        "seconds": best,
        "env_steps_per_s": batch * steps / best,
        "ms_per_batched_step": 1e3 * best / steps,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 50, 2400, 24000])
    p.add_argument("--steps", type=int, default=100, help="env steps per env in each timed call")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--solver-iterations", type=int, default=1)
    p.add_argument("--ls-iterations", type=int, default=1)
    p.add_argument("--warmstart", action="store_true", help="keep MuJoCo's solver warm start")
    p.add_argument(
        "--jacobian",
        nargs="+",
        choices=["dense", "sparse"],
        default=["dense"],
        help="MJX's mass-matrix layouts to time, each over every batch size (Reacher(jacobian=...))",
    )
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="threads for mujoco.rollout")
    p.add_argument(
        "--rollout-batch",
        type=int,
        nargs="*",
        default=None,
        help="batch sizes for mujoco.rollout (default: the MJX sizes up to 2400)",
    )
    p.add_argument("--no-mujoco", action="store_true", help="skip the C MuJoCo rows")
    p.add_argument(
        "--profile",
        action="store_true",
        help="also profile one call of each MJX batch size: kernels and device-busy time per env step",
    )
    p.add_argument("--top", type=int, default=12, help="--profile: the kernels listed, by time")
    p.add_argument("--trace-dir", default="/tmp/lapsrl_reacher_profile", help="--profile: where traces go")
    p.add_argument("--out", type=str, default=None, help="write the rows as JSON here")
    args = p.parse_args()
    if args.steps < 1 or args.repeats < 1 or args.top < 1 or min(args.batch_sizes) < 1:
        p.error("--steps, --repeats, --top and every batch size must be at least 1")

    prof = {"trace_dir": args.trace_dir, "top": args.top} if args.profile else None
    rows = []
    for jacobian in args.jacobian:
        env = Reacher(args.solver_iterations, args.ls_iterations, args.warmstart, jacobian=jacobian)
        for b in args.batch_sizes:
            rows.append(bench_mjx(env, b, args.steps, args.repeats, prof))
            rows[-1]["jacobian"] = jacobian
            print(f"  done mjx batch {b} ({jacobian})", flush=True)
            if prof is not None:
                title = f"MJX Reacher env step, batch {b}, {jacobian} mass matrix"
                print(profiling.format_profile(rows[-1]["profile"], title))
    if not args.no_mujoco:
        model = mujoco.MjModel.from_xml_path(
            os.path.join(os.path.dirname(__file__), "..", "lapsrl_mjx", "envs", "assets", "reacher.xml")
        )
        rows.append(bench_mujoco_loop(model, max(args.steps, 1000), args.repeats))
        sizes = (
            args.rollout_batch
            if args.rollout_batch is not None
            else [b for b in args.batch_sizes if b <= 2400]
        )
        for b in sizes:
            rows.append(bench_mujoco_rollout(model, b, args.steps, args.repeats, args.threads))

    meta = {
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
        "devices": [str(d) for d in jax.devices()],
        "device_kind": jax.devices()[0].device_kind,
        "host": platform.node(),
        "cpu_count": os.cpu_count(),
        "solver_iterations": args.solver_iterations,
        "ls_iterations": args.ls_iterations,
        "warmstart": args.warmstart,
        "steps": args.steps,
    }
    print(
        f"\nReacher env steps/s (one env step = {FRAME_SKIP} physics steps); {meta['device_kind']}, "
        f"jax {meta['jax']}, mujoco {meta['mujoco']}"
    )
    print(
        f"{'backend':<22} {'matrix':>6} {'batch':>6} {'steps':>6} {'env-steps/s':>13} {'ms/batched step':>16}"
    )
    for r in rows:
        print(
            f"{r['backend']:<22} {r.get('jacobian', '-'):>6} {r['batch']:>6} {r['steps']:>6} "
            f"{r['env_steps_per_s']:>13,.0f} {r['ms_per_batched_step']:>16.3f}"
        )
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=2)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
