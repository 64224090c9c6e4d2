"""The Reacher LaPSRL step size: does the paper's Algorithm 3 schedule let SARAH-LD learn the MLP?

Part (a), arithmetic only: for ``alpha = a n`` with ``a`` in {1e4, 1e5} (the paper's), ``L = alpha / n``,
Algorithm 3's step size (``samplers/schedule.py``), the Langevin time ``steps x eta`` of 150,000 steps,
and per step the drift ``eta |grad F|`` against the noise ``sqrt(2 eta / n)`` (per coordinate, RMS over
coordinates), with ``|grad F|`` measured at a prior draw on random-policy data of ``n`` transitions;
``ulp/2`` is half a float32 ulp of the RMS weight (a drift below it is rounded away).

Part (b), fits on random-policy MJX Reacher transitions (``--train-episodes`` for training,
``--test-episodes`` held out, 50 steps each): (1) a plain optax Adam fit (the floor) for the model's
parametrisation choices (delta / absolute targets, normalised / raw units, activation); (2) the chain's
sample after ``--steps`` SARAH-LD steps from a prior draw for the paper-literal schedules and the
variants proposed in ``sweeps/reacher.toml``. Metrics: training NLL per datum (the sampler's ``F``
without the prior), held-out one-step fingertip error (m, model vs MJX after one step from the true
state) and 50-step open-loop fingertip error (m, mean over the episode's 50 steps, replaying the
held-out actions from the true initial state).

Part (c), ``--part noise``: is the likelihood's std 0.5 (on the normalised targets) the size of the
model's error? An Adam fit (the floor) on ``--train-episodes`` random-policy episodes; per target
coordinate the RMS residual on the training and the held-out transitions, the std that maximises the
held-out likelihood (the RMS over coordinates), and the information ratio ``(0.5 / std)^2`` (how many
times the data's weight in the posterior the likelihood leaves out). Also the RMS residual a training
NLL per datum implies at std 0.5 (``--nll``: e.g. the NLL a run's metrics give), ``std sqrt(2 (NLL -
c) / k)`` with ``c = k (log std + log(2 pi) / 2)``.

Examples (CPU)::

    PYTHONPATH=$PWD nice python3 benchmarks/studies/reacher_stepsize.py --part a
    PYTHONPATH=$PWD nice python3 benchmarks/studies/reacher_stepsize.py --part adam
    PYTHONPATH=$PWD nice python3 benchmarks/studies/reacher_stepsize.py --part sampler --steps 150000
    PYTHONPATH=$PWD nice python3 benchmarks/studies/reacher_stepsize.py --part noise \\
        --train-episodes 100 --nll 0.9468
"""

from __future__ import annotations

import argparse
import math
import os
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from lapsrl_mjx.envs import reacher_model
from lapsrl_mjx.models import dynamics, mlp, priors
from lapsrl_mjx.samplers import sarah_ld
from lapsrl_mjx.samplers.schedule import Schedule

STD = 0.5  # the paper's likelihood std
PRIOR = priors.Gaussian(0.0, math.sqrt(0.1))  # N(0, 0.1), 0.1 read as a variance
HIDDEN = (128, 128)
SIZES = (reacher_model.IN_DIM, *HIDDEN, reacher_model.OUT_DIM)  # the package's network


def random_episodes(key, episodes: int, length: int = 50):
    """Random-policy MJX Reacher episodes: q, qvel ``[E, T+1, 2]``, actions ``[E, T, 2]``."""
    from lapsrl_mjx.envs.reacher import Reacher

    env = Reacher()
    params = env.default_params()

    def one(k):
        k_reset, k_act = jax.random.split(k)
        state, _ = env.reset(k_reset, params)
        actions = jax.random.uniform(k_act, (length, 2), minval=-1.0, maxval=1.0)

        def body(s, a):
            s = env.step(s, a, params).state
            return s, (s.qpos[:2], s.qvel[:2])

        _, (q, qv) = jax.lax.scan(body, state, actions)
        q = jnp.concatenate([state.qpos[None, :2], q])
        qv = jnp.concatenate([state.qvel[None, :2], qv])
        return q, qv, actions

    return jax.jit(jax.vmap(one))(jax.random.split(key, episodes))


# The model's parametrisations compared in part adam: the package's (models/dynamics.py: delta targets in
# normalised units, reacher_model.SCALES) and the two it was chosen against, absolute targets
# [cos q', sin q', qvel' / vel] and raw units (no normalisation, UNIT).
UNIT = reacher_model.Scales(1.0, 1.0, 1.0)


def features(q, qvel, action, sc):
    return jnp.concatenate([jnp.cos(q), jnp.sin(q), qvel / sc.vel, action], axis=-1)


def predict(theta, q, qvel, action, param, act, sc):
    """The next ``(q', qvel')`` of a model with targets ``param`` (``"delta"``, ``"absolute"``) in ``sc``."""
    y = mlp.apply(theta, features(q, qvel, action, sc), act)
    if param == "delta":
        return q + sc.dq * y[..., :2], qvel + sc.dv * y[..., 2:]
    return jnp.arctan2(y[..., 2:4], y[..., 0:2]), sc.vel * y[..., 4:6]


def to_rows(ep, param, sc):
    q, qv, a = ep
    q0, v0, q1, v1 = q[:, :-1], qv[:, :-1], q[:, 1:], qv[:, 1:]
    if param == "delta":
        y = jnp.concatenate([(q1 - q0) / sc.dq, (v1 - v0) / sc.dv], axis=-1)
    else:
        y = jnp.concatenate([jnp.cos(q1), jnp.sin(q1), v1 / sc.vel], axis=-1)
    rows = {"x": features(q0, v0, a, sc), "y": y}
    return jax.tree.map(lambda x: x.reshape(-1, x.shape[-1]), rows)


def rollout_error(theta, q0, qvel0, actions, q_true, param, act, sc):
    """Fingertip error ``[T]`` (m) of the model rolled out open loop from ``(q0, qvel0)`` under
    ``actions [T, 2]`` against the true angles ``q_true [T, 2]`` after each step."""

    def body(s, a):
        q, qv = predict(theta, s[0], s[1], a, param, act, sc)
        return (q, qv), q

    _, q_model = jax.lax.scan(body, (q0, qvel0), actions)
    return jnp.linalg.norm(reacher_model.fingertip(q_model) - reacher_model.fingertip(q_true), axis=-1)


def evaluate(theta, train_rows, test_ep, param, act, sc):
    """(training NLL per datum, one-step fingertip error, 50-step open-loop fingertip error), metres."""
    n = train_rows["x"].shape[0]
    nll = float(dynamics.mean_nll(theta, train_rows, n, STD, act))
    q, qv, a = test_ep
    q1, _ = predict(theta, q[:, :-1], qv[:, :-1], a, param, act, sc)
    one = float(
        jnp.mean(jnp.linalg.norm(reacher_model.fingertip(q1) - reacher_model.fingertip(q[:, 1:]), axis=-1))
    )
    roll = jax.vmap(lambda q0, v0, aa, qt: rollout_error(theta, q0, v0, aa, qt, param, act, sc))
    multi = roll(q[:, 0], qv[:, 0], a, q[:, 1:])
    return nll, one, float(jnp.mean(multi))


def adam_fit(key, rows, act, steps=3000, lr=1e-3):
    theta = mlp.init(key, (reacher_model.IN_DIM, *HIDDEN, rows["y"].shape[-1]), "torch")
    opt = optax.adam(lr)
    n = rows["x"].shape[0]

    def loss(th):
        return dynamics.mean_nll(th, rows, n, STD, act)

    @jax.jit
    def run(theta):
        def body(c, _):
            th, s = c
            g = jax.grad(loss)(th)
            u, s = opt.update(g, s, th)
            return (optax.apply_updates(th, u), s), None

        (theta, _), _ = jax.lax.scan(body, (theta, opt.init(theta)), None, length=steps)
        return theta

    return run(theta)


SAMPLER_VARIANTS = {
    # name: (alpha_per_n, eps); eps None = Algorithm 2's 1/l
    "paper_alpha_10000n": (1e4, None),
    "paper_alpha_100000n": (1e5, None),
    "sqrt_branch_alpha_1n": (1.0, 1e6),  # eps large: the sqrt(n) branch binds
    "sqrt_branch_alpha_4n": (4.0, 1e6),  # sweeps/reacher.toml's learns_sqrt_branch_4n
}


def part_a(rows_by_n):
    d = mlp.num_params(dynamics.init_like(SIZES))
    print(f"d = {d} (2x128 MLP, 8 inputs, 4 outputs); 150,000 steps; eps = Algorithm 2's 1/l (l = n/50 + 1)")
    print(
        "| variant (alpha) | n | eta | binding branch | steps x eta | RMS drift/step | noise/step "
        "| drift/noise | RMS weight | ulp/2 | drift < ulp/2 |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    theta0 = priors.sample_prior(jax.random.key(1), PRIOR, dynamics.init_like(SIZES))
    flat0, _ = jax.flatten_util.ravel_pytree(theta0)
    rms_w = float(jnp.sqrt(jnp.mean(flat0**2)))
    half_ulp = float(np.spacing(np.float32(rms_w))) / 2
    for name in SAMPLER_VARIANTS:
        a, eps = SAMPLER_VARIANTS[name]
        for n, rows in rows_by_n.items():
            ep = n // 50 + 1
            sched = Schedule(alpha_per_n=a, eps=eps, fixed_steps=150_000)
            eta, _ = sched(n, d, ep)
            eta = float(eta)
            first = 1.0 / (16 * math.sqrt(2) * a * math.sqrt(n))
            branch = "sqrt(n)" if abs(eta - first) < 1e-3 * first else "eps/d"

            def F(th, rows=rows, n=n):
                return dynamics.mean_nll(th, rows, n, STD, "tanh") - priors.log_prior(PRIOR, th) / n

            g, _ = jax.flatten_util.ravel_pytree(jax.grad(F)(theta0))
            drift = eta * float(jnp.sqrt(jnp.mean(g**2)))
            noise = math.sqrt(2 * eta / n)
            print(
                f"| {name} ({a:g} n) | {n} | {eta:.3g} | {branch} | {150_000 * eta:.3g} | {drift:.3g} "
                f"| {noise:.3g} | {drift / noise:.3g} | {rms_w:.3g} | {half_ulp:.3g} | {drift < half_ulp} |"
            )


def part_adam(train_ep, test_ep):
    print("Adam (lr 1e-3, 3000 full-batch steps, torch init), the floor; errors in m on held-out episodes")
    print("| targets | units | activation | train NLL/datum | one-step tip error | 50-step tip error |")
    print("|---|---|---|---|---|---|")
    combos = [
        ("delta", "normalised", "tanh"),
        ("delta", "normalised", "silu"),
        ("delta", "normalised", "relu"),
        ("delta", "raw", "tanh"),
        ("absolute", "normalised", "tanh"),
        ("absolute", "raw", "tanh"),
    ]
    for param, units, act in combos:
        sc = reacher_model.SCALES if units == "normalised" else UNIT
        rows = to_rows(train_ep, param, sc)
        theta = adam_fit(jax.random.key(0), rows, act)
        nll, one, multi = evaluate(theta, rows, test_ep, param, act, sc)
        print(f"| {param} | {units} | {act} | {nll:.4f} | {one:.5f} | {multi:.4f} |")


TARGETS = ("dq0 / 0.1", "dq1 / 0.1", "dqvel0 / 2", "dqvel1 / 2")  # the delta targets (reacher_model.SCALES)


def nll_residual(nll: float, k: int = 4, std: float = STD) -> float:
    """The RMS residual per target coordinate that a mean NLL per datum at likelihood std ``std`` implies."""
    c = k * (math.log(std) + 0.5 * math.log(2.0 * math.pi))
    return std * math.sqrt(max(2.0 * (nll - c) / k, 0.0))


def part_noise(train_ep, test_ep, nlls):
    param, act, sc = "delta", "tanh", reacher_model.SCALES
    rows, test = to_rows(train_ep, param, sc), to_rows(test_ep, param, sc)
    theta = adam_fit(jax.random.key(0), rows, act)

    def rms(r):
        res = r["y"] - jax.vmap(lambda x: mlp.apply(theta, x, act))(r["x"])
        return np.sqrt(np.mean(np.square(np.asarray(res)), axis=0))

    tr, te = rms(rows), rms(test)
    n, nt = rows["x"].shape[0], test["x"].shape[0]
    print(f"Adam floor (lr 1e-3, 3000 full-batch steps) on {n} random-policy transitions, {nt} held out;")
    print("residuals on the normalised delta targets (the likelihood's units), likelihood std 0.5")
    print("\n| target | RMS residual, training | RMS residual, held out | 0.5 / held-out RMS |")
    print("|---|---|---|---|")
    fit = float(np.sqrt(np.mean(te**2)))
    for name, a, b in [*zip(TARGETS, tr, te, strict=True), ("all (RMS)", np.sqrt(np.mean(tr**2)), fit)]:
        print(f"| {name} | {a:.4f} | {b:.4f} | {STD / b:.1f} |")
    print()
    nll_fit, nll_half = (float(dynamics.mean_nll(theta, test, nt, std, act)) for std in (fit, STD))
    print(
        f"held-out maximum-likelihood std (one for all targets): {fit:.4f}; held-out NLL/datum "
        f"{nll_fit:.3f} at it, {nll_half:.3f} at 0.5; information ratio (0.5 / std)^2 = "
        f"{(STD / fit) ** 2:.0f}"
    )
    for x in nlls:
        r = nll_residual(x)
        print(f"train NLL/datum {x:g} at std 0.5 (4 targets) implies an RMS residual of {r:.4f}")


def part_sampler(train_ep, test_ep, steps, names):
    param, act, sc = "delta", "tanh", reacher_model.SCALES
    rows = to_rows(train_ep, param, sc)
    n = rows["x"].shape[0]
    d = mlp.num_params(dynamics.init_like(SIZES))
    ep = n // 50 + 1
    theta0 = priors.sample_prior(jax.random.key(1), PRIOR, dynamics.init_like(SIZES))
    nll0, one0, multi0 = evaluate(theta0, rows, test_ep, param, act, sc)
    print(f"n = {n} training transitions, d = {d}, {steps} SARAH-LD steps from a prior draw, tanh, delta")
    print(
        "| variant | eta | steps x eta | train NLL/datum | one-step tip error | 50-step tip error "
        "| finite | s |"
    )
    print("|---|---|---|---|---|---|---|---|")
    print(f"| prior draw (start) | - | - | {nll0:.4g} | {one0:.4f} | {multi0:.4f} | True | - |")
    theta_adam = adam_fit(jax.random.key(0), rows, act)
    nll, one, multi = evaluate(theta_adam, rows, test_ep, param, act, sc)
    print(f"| Adam floor | - | - | {nll:.4f} | {one:.5f} | {multi:.4f} | True | - |")

    def ll(th, x):
        return dynamics.log_likelihood(th, x, STD, act)

    def lp(th):
        return priors.log_prior(PRIOR, th)

    @jax.jit
    def chain(key, eta):
        return sarah_ld.sample(key, ll, lp, rows, n, theta0, step_size=eta, num_steps=steps, max_steps=steps)[
            0
        ]

    for name in names:
        a, eps = SAMPLER_VARIANTS[name]
        eta, _ = Schedule(alpha_per_n=a, eps=eps, fixed_steps=steps)(n, d, ep)
        t0 = time.perf_counter()
        theta = jax.block_until_ready(chain(jax.random.key(2), eta))
        dt = time.perf_counter() - t0
        finite = bool(jnp.all(jnp.isfinite(jax.flatten_util.ravel_pytree(theta)[0])))
        nll, one, multi = evaluate(theta, rows, test_ep, param, act, sc)
        print(
            f"| {name} | {float(eta):.3g} | {steps * float(eta):.3g} | {nll:.4g} | {one:.4f} | {multi:.4f} "
            f"| {finite} | {dt:.0f} |",
            flush=True,
        )


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--part", choices=("a", "adam", "sampler", "noise"), required=True)
    p.add_argument("--train-episodes", type=int, default=10)
    p.add_argument("--test-episodes", type=int, default=20)
    p.add_argument("--steps", type=int, default=150_000)
    p.add_argument("--variants", nargs="*", default=list(SAMPLER_VARIANTS))
    p.add_argument("--nll", type=float, nargs="*", default=[], help="part noise: NLLs per datum to convert")
    p.add_argument("--cache", default="", help="npz file for the episodes (written once, then read)")
    args = p.parse_args()
    print(f"jax {jax.__version__} on {jax.default_backend()}")
    # one batch of episodes, so MJX compiles once: [0, 100) for part a, then test, then train
    total = 100 + args.test_episodes + args.train_episodes
    if args.cache and os.path.exists(args.cache):
        with np.load(args.cache) as z:
            eps = tuple(jnp.asarray(z[k]) for k in ("q", "qvel", "action"))
    else:
        eps = random_episodes(jax.random.key(100), total)
        if args.cache:
            np.savez(args.cache, q=eps[0], qvel=eps[1], action=eps[2])
    if eps[0].shape[0] < total:
        raise SystemExit(f"{args.cache} holds {eps[0].shape[0]} episodes, {total} needed")
    test_ep = tuple(x[100 : 100 + args.test_episodes] for x in eps)
    train_ep = tuple(x[100 + args.test_episodes : total] for x in eps)
    if args.part == "a":
        rows = to_rows(tuple(x[:100] for x in eps), "delta", reacher_model.SCALES)
        part_a({n: jax.tree.map(lambda x, n=n: x[:n], rows) for n in (50, 500, 5000)})
    elif args.part == "adam":
        part_adam(train_ep, test_ep)
    elif args.part == "noise":
        part_noise(train_ep, test_ep, args.nll)
    else:
        part_sampler(train_ep, test_ep, args.steps, args.variants)


if __name__ == "__main__":
    main()
