"""The CUDA kernel's driver, noise and contract (benchmarks/kernels/cuda_sarah.py): on the CPU, the noise's
Philox is the published one and its normals are standard and independent, and ``inner`` driven by the
contract's XLA form runs the XLA step's chain with that noise; on a GPU (with nvcc), the kernel matches
its contract."""

import functools
import shutil
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks.kernels import cuda_sarah
from benchmarks.kernels.pallas_sarah import MLPTarget, noise_seed
from lapsrl_mjx.models import dynamics, mlp, mlp_grad, priors
from lapsrl_mjx.samplers import sarah_ld

SIZES = (8, 128, 128, 4)
TARGET = MLPTarget(SIZES, "tanh", 0.5, 0.3)
ON_GPU = jax.default_backend() == "gpu" and shutil.which("nvcc") is not None
STEP_CASES = [(8, 4, 71), (3, 1, 16), (15, 8, 90)]  # in, out, minibatch cap
# the steps kernel's builds: one block a chain, a cluster of two, and the default (the cluster while every
# chain's pair is resident at once, else one block)
BUILDS = [("SARAH_ONE_BLOCK",), ("SARAH_CLUSTER",), ()]
GRAD_CASES = [(8, 4, 500, 300), (3, 1, 37, 37), (15, 8, 200, 1)]  # in, out, rows, rows used


@pytest.fixture(scope="module", autouse=True)
def _kernels_built_at_once():
    # on a GPU, the contract tests' builds in parallel (one nvcc each) before the first test needs one
    if ON_GPU:
        builds = {(i, o, cuda_sarah.padded_rows(b), d) for i, o, b in STEP_CASES for d in BUILDS}
        builds |= {(i, o, cuda_sarah.MAX_ROWS, ()) for i, o, *_ in GRAD_CASES}
        with ThreadPoolExecutor(len(builds)) as pool:
            list(pool.map(lambda b: cuda_sarah.build(*b[:3], defines=b[3]), sorted(builds)))


def _chain(
    steps_fn=None, block=3, num_steps=23, n=60, key=None, max_steps=None, full_grad=None, defines=None
):
    like = mlp.init(jax.random.key(0), SIZES)
    rng = np.random.default_rng(0)
    data = {
        "x": jnp.asarray(rng.normal(size=(100, 8)), jnp.float32),
        "y": jnp.asarray(rng.normal(size=(100, 4)), jnp.float32),
    }

    def ll(theta, row):
        return jnp.sum(
            priors.normal_log_density(row["y"], mlp.apply(theta, row["x"], precision="highest"), 0.5)
        )

    if defines is not None:  # the kernel itself (cuda_steps), built with these macros
        opts = cuda_sarah.sample_options(TARGET, block=block, defines=defines)
    elif steps_fn is None:
        opts = {
            "loglik_grad_difference": mlp_grad.loglik_grad_fn(
                SIZES, 0.5, "tanh", "highest", signs=(1.0, -1.0)
            ),
            "noise": cuda_sarah.noise(TARGET),
        }
    else:
        opts = cuda_sarah.sample_options(
            TARGET, block=block, steps_fn=steps_fn, full=full_grad is not None, grad_fn=full_grad
        )
    theta, info = sarah_ld.sample(
        jax.random.key(3) if key is None else key,
        ll,
        lambda th: priors.log_prior(priors.Gaussian(0.0, 0.3), th),
        data,
        n,
        like,
        step_size=1e-3,
        num_steps=num_steps,
        max_steps=max_steps or num_steps,
        **opts,
    )
    return jnp.concatenate([jnp.ravel(a) for a in jax.tree.leaves(theta)]), like


def test_philox_is_the_published_philox4x32_10():
    # Random123's known-answer vectors for philox4x32-10: (counter, key) -> output
    m = 0xFFFFFFFF
    cases = [
        ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
        ((m, m, m, m), (m, m), (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
        (
            (0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344),
            (0xA4093822, 0x299F31D0),
            (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1),
        ),
    ]
    for (c0, c1, c2, c3), (k0, k1), want in cases:
        got = cuda_sarah.philox(c0, c1, k0, k1, c2, c3)
        assert tuple(int(w) for w in got) == want


@pytest.mark.parametrize("in_dim, out_dim", [(3, 1), (8, 4), (15, 8)])
def test_the_noise_layout_uses_each_normal_once(in_dim, out_dim):
    anchor, slot = cuda_sarah.noise_layout(in_dim, out_dim)
    d = in_dim * 128 + 128 + 128 * 128 + 128 + 128 * out_dim + out_dim
    assert anchor.shape == (d,) and anchor.min() >= 0 and anchor.max() < d
    assert slot.min() >= 0 and slot.max() <= 3
    assert len(set(zip(anchor.tolist(), slot.tolist(), strict=True))) == d  # no normal used twice


def test_every_parameter_draws_its_own_normal():
    anchor, slot = cuda_sarah.noise_layout(8, 4)
    d = 8 * 128 + 128 + 128 * 128 + 128 + 128 * 4 + 4
    seed = jnp.asarray([7, 11], jnp.uint32)
    z = np.asarray(jax.vmap(lambda k: cuda_sarah.kernel_noise(8, 4, seed, k))(jnp.arange(4)), np.float64)
    other = np.asarray(cuda_sarah.kernel_noise(8, 4, jnp.asarray([7, 12], jnp.uint32), 0), np.float64)
    n = z.size
    assert abs(z.mean()) < 4 / np.sqrt(n) and abs(z.var() - 1) < 4 * np.sqrt(2 / n)
    share = np.mean(np.abs(z) > 2)  # the normal's tails: P(|z| > 2) = 0.0455
    assert abs(share - 0.0455) < 4 * np.sqrt(0.0455 * 0.9545 / n)

    def uncorrelated(a, b):
        assert abs(np.corrcoef(a, b)[0, 1]) < 4 / np.sqrt(len(a))

    uncorrelated(z[0], z[1])  # two steps
    uncorrelated(z[0], other)  # two seeds
    full = np.flatnonzero(np.bincount(anchor, minlength=d) == 4)  # the counters whose four normals are used
    grid = np.full((d, 4), np.nan)
    grid[anchor, slot] = z[0]
    for i in range(4):  # the four normals of a counter
        for j in range(i + 1, 4):
            uncorrelated(grid[full, i], grid[full, j])


def test_the_noise_drives_sarah_ld_to_an_exact_posterior():
    # x_i ~ N(mu, 0.5^2), mu ~ N(0, 1): SARAH-LD's last iterates of 4000 chains with the kernel's generator
    # (four normals a Philox counter) have the posterior's mean and variance (4 standard errors, plus the
    # unadjusted Langevin bias h lam / 2 = 1% of the variance)
    n, cap, chains, noise_sd = 50, 64, 4000, 0.5
    rng = np.random.default_rng(0)
    x = np.zeros(cap, np.float32)
    x[:n] = rng.normal(0.3, noise_sd, n)
    lam = 1.0 + n / noise_sd**2
    post_mean, post_var = (x[:n].sum() / noise_sd**2) / lam, 1.0 / lam
    eta, steps = 0.02 * n / lam, 400

    def draw(key, step, shape, dtype):
        e = np.arange(int(np.prod(shape)))
        z = cuda_sarah.counter_normals(e - e % 4, e % 4, noise_seed(key), step)
        return z.reshape(shape).astype(dtype)

    def one(key):
        theta, _ = sarah_ld.sample(
            key,
            lambda th, xi: -0.5 * ((xi - th["mu"]) / noise_sd) ** 2,
            lambda th: priors.log_prior(priors.Gaussian(0.0, 1.0), th),
            jnp.asarray(x),
            n,
            {"mu": jnp.zeros((), jnp.float32)},
            step_size=eta,
            num_steps=steps,
            max_steps=steps,
            noise=draw,
        )
        return theta["mu"]

    mu = np.asarray(jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(1), chains)), np.float64)
    assert abs(mu.mean() - post_mean) < 4 * np.sqrt(post_var / chains) + 1e-3 * abs(post_mean)
    assert abs(mu.var(ddof=1) - post_var) < (4 * np.sqrt(2 / (chains - 1)) + 0.015) * post_var


def test_inner_with_the_contract_runs_the_xla_chain():
    xla, start = _chain()
    drv, _ = _chain(functools.partial(cuda_sarah.reference, SIZES))
    moved = np.linalg.norm(xla - np.concatenate([np.ravel(a) for a in jax.tree.leaves(start)]))
    assert moved > 1e-2  # the chain moved: the comparison below is not of two unmoved starts
    np.testing.assert_allclose(drv, xla, rtol=0, atol=2e-5 * moved)


def test_inner_block_boundaries_do_not_change_the_chain():
    # 23 steps, epochs of ceil(sqrt(60)) = 8: blocks of 3 and of 8 cut the epochs differently
    a, _ = _chain(functools.partial(cuda_sarah.reference, SIZES), block=3)
    b, _ = _chain(functools.partial(cuda_sarah.reference, SIZES), block=8)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)


def test_vmapped_chains_of_different_lengths_each_run_their_own_steps():
    # vmapped, the launches go on while any chain has steps left (no select of the chains' state): one
    # that is done must be left as it is, so each chain equals its own run alone
    ref = functools.partial(cuda_sarah.reference, SIZES)
    keys, steps = jax.random.split(jax.random.key(5), 3), jnp.asarray([23, 9, 16])

    def one(key, num_steps):
        return _chain(ref, key=key, num_steps=num_steps, max_steps=23)[0]

    together = np.asarray(jax.jit(jax.vmap(one))(keys, steps))
    for c in range(3):
        alone = np.asarray(_chain(ref, key=keys[c], num_steps=int(steps[c]))[0])
        np.testing.assert_allclose(together[c], alone, rtol=0, atol=1e-6)
    assert np.abs(together[1] - together[0]).max() > 1e-4  # the chains differ: not one chain three times


def test_the_vmapped_launches_select_no_chain_state():
    # vmap's own rule for a loop whose condition differs across chains selects every chain's state after
    # each launch (three selects of [chains, parameters] here, without the custom rule); the launches'
    # loop has none: a launch itself leaves a finished chain alone
    import re

    d = dynamics.num_params(SIZES)

    def launch(th0, th1, v, *rest):  # the kernel's stand-in, without a loop of its own: counts launches
        return th0 + (rest[-1] > 0), th1, v

    run = cuda_sarah.inner(TARGET, block=4, steps_fn=launch)
    data = {"x": jnp.zeros((30, 8)), "y": jnp.zeros((30, 4))}
    ctx = sarah_ld.Context(data, *map(jnp.asarray, (30, 30.0, 1e-3, 1e-2, 6, 6)), jnp.full((6,), 1 / 6))

    def one(key, end, pos):
        return run(key, sarah_ld.State(pos, pos, jnp.zeros(d), jnp.asarray(1, jnp.int32)), ctx, end)

    args = (jax.random.split(jax.random.key(0), 3), jnp.asarray([5, 7, 9]), jnp.zeros((3, d)))
    hlo = jax.jit(jax.vmap(one)).lower(*args).as_text()
    assert "while" in hlo
    assert not re.findall(rf"stablehlo.select.*tensor<3x{d}xf32>", hlo)
    got = jax.jit(jax.vmap(one))(*args)
    np.testing.assert_array_equal(got.step, [5, 7, 9])  # each chain ran to its own end
    np.testing.assert_array_equal(got.position[:, 0], [1.0, 2.0, 2.0])  # launches of up to 4 steps


def test_the_sampler_builds_the_kernel_with_the_macros_asked_for(monkeypatch):
    # sample_options(defines=...) (mlp_chain.py --define): the steps kernel is the build of those macros,
    # at the minibatch cap's padded rows; the contract stands in for it, so the chain is the XLA chain
    built = []

    def steps(in_dim, out_dim, rows, defines=()):
        built.append((in_dim, out_dim, rows, defines))
        return functools.partial(cuda_sarah.reference, SIZES)

    monkeypatch.setattr(cuda_sarah, "cuda_steps", steps)
    _chain(block=4, num_steps=9, defines=("SARAH_TILE2",))
    assert built and set(built) == {(8, 4, cuda_sarah.padded_rows(8), ("SARAH_TILE2",))}


def test_a_wrong_slot_order_is_caught():
    # the driver's odd/even slot choice matters: swapping the kernel's slots changes the chain
    def swapped(*args):
        t0, t1, v = cuda_sarah.reference(SIZES, *args)
        return t1, t0, v

    xla, _ = _chain()
    bad, _ = _chain(swapped)
    assert np.abs(bad - xla).max() > 1e-4


def _grad_inputs(key, chains, rows, in_dim, out_dim, used):
    d = dynamics.num_params((in_dim, 128, 128, out_dim))
    ks = jax.random.split(key, 3)
    theta = 0.3 * jax.random.normal(ks[0], (chains, d))
    x = jax.random.normal(ks[1], (chains, rows, in_dim))
    y = jax.random.normal(ks[2], (chains, rows, out_dim))
    w = jnp.broadcast_to((jnp.arange(rows) < used).astype(jnp.float32), (chains, rows))
    inv_var = jnp.asarray([4.0, 1.0, 156.25][:chains])  # std 0.5, 1, 0.08: each chain its own
    return theta, x, y, w, inv_var


def test_the_full_gradient_is_each_chain_s_likelihood_gradient():
    # full_gradient with the kernel's contract in its place: under vmap every chain's gradient at its own
    # likelihood std (traced), for one point and for two
    theta, x, y, w, inv_var = _grad_inputs(jax.random.key(1), 3, 40, 8, 4, used=29)

    def one(th, xc, yc, wc, iv):
        target = MLPTarget(SIZES, "tanh", jax.lax.rsqrt(iv), 0.3)
        full = cuda_sarah.full_gradient(target, grad_fn=functools.partial(cuda_sarah.grad_reference, SIZES))
        return full(jnp.stack([th, 2.0 * th]), {"x": xc, "y": yc}, wc)

    got = jax.jit(jax.vmap(one))(theta, x, y, w, inv_var)
    assert got.shape == (3, 2, theta.shape[1])
    for c, std in enumerate((0.5, 1.0, 0.08)):
        fn = mlp_grad.loglik_grad_fn(SIZES, std, "tanh", "highest")
        want = fn(jnp.stack([theta[c], 2.0 * theta[c]]), {"x": x[c], "y": y[c]}, w[c])
        np.testing.assert_allclose(got[c], want, rtol=1e-5, atol=1e-5 * float(jnp.abs(want).max()))


@pytest.mark.parametrize("splits", [2, 3])
def test_a_chain_s_rows_cut_into_parts_give_the_same_gradient(splits):
    # 40 rows in 2 parts of 20, or 3 of 14 (2 rows of zero weight padding the last)
    theta, x, y, w, _ = _grad_inputs(jax.random.key(4), 1, 40, 8, 4, used=33)
    ref = functools.partial(cuda_sarah.grad_reference, SIZES)
    rows = {"x": x[0], "y": y[0]}
    whole = cuda_sarah.full_gradient(TARGET, grad_fn=ref)(theta, rows, w[0])
    parts = cuda_sarah.full_gradient(TARGET, grad_fn=ref, splits=splits)(theta, rows, w[0])
    np.testing.assert_allclose(parts, whole, rtol=1e-5, atol=1e-5 * float(jnp.abs(whole).max()))
    with pytest.raises(ValueError, match="splits"):
        cuda_sarah.full_gradient(TARGET, splits=0)


def test_the_sampler_takes_the_kernel_s_full_gradients():
    # sample_options(full=True): the epochs' full gradients by the kernel (its contract here) run the
    # XLA chain; a full gradient off by 5% does not
    ref = functools.partial(cuda_sarah.grad_reference, SIZES)
    steps = functools.partial(cuda_sarah.reference, SIZES)
    xla, start = _chain()
    moved = np.linalg.norm(xla - np.concatenate([np.ravel(a) for a in jax.tree.leaves(start)]))
    full, _ = _chain(steps, full_grad=ref)
    np.testing.assert_allclose(full, xla, rtol=0, atol=2e-5 * moved)
    off, _ = _chain(steps, full_grad=lambda *a: 1.05 * ref(*a))
    assert np.abs(off - xla).max() > 5 * 2e-5 * moved  # five times the tolerance above


def test_the_full_gradient_timing_sums_the_blocks_it_times():
    # cuda_sarah_check --time-grad, the contract in the kernel's place: both gradients summed over the
    # blocks equal the contract's sum (the XLA gradient at the sweep's precision: float32 on the CPU, TF32
    # products on a GPU)
    from benchmarks.studies.cuda_sarah_check import time_full_gradient

    ref = functools.partial(cuda_sarah.grad_reference, SIZES)
    row = time_full_gradient(2, n=60, block=20, grad_fn=ref)
    xla_tol = 1e-5 if jax.default_backend() == "cpu" else 2e-3
    assert row["kernel_rel_err"] < 1e-6 and row["xla_rel_err"] < xla_tol
    assert row["kernel_us"] > 0 and row["xla_us"] > 0


def test_targets_the_kernel_cannot_run_are_refused():
    with pytest.raises(ValueError, match="128"):
        cuda_sarah.check_target(MLPTarget((8, 64, 64, 4), "tanh", 0.5, 0.3))
    with pytest.raises(ValueError, match="outputs"):
        cuda_sarah.check_target(MLPTarget((8, 128, 128, 9), "tanh", 0.5, 0.3))
    with pytest.raises(ValueError, match="tanh"):
        cuda_sarah.check_target(MLPTarget(SIZES, "relu", 0.5, 0.3))
    with pytest.raises(ValueError, match="rows"):
        cuda_sarah.build(8, 4, 72)
    with pytest.raises(ValueError, match="rows"):  # 112 rows' activations do not fit a block's shared memory
        cuda_sarah.build(8, 4, 112)


@pytest.mark.skipif(not ON_GPU, reason="needs a GPU and nvcc")
@pytest.mark.parametrize("defines", BUILDS, ids=["block", "cluster", "default"])
@pytest.mark.parametrize("in_dim, out_dim, b_cap", STEP_CASES)
def test_the_kernel_matches_its_contract(in_dim, out_dim, b_cap, defines):
    from benchmarks.studies.cuda_sarah_check import random_inputs

    sizes = (in_dim, 128, 128, out_dim)
    # each chain its own step size, noise, likelihood std (0.5, 0.08 as the fitted-std variant's, 1) and prior
    scalars = jnp.asarray([[1e-4, 1e-3, 4.0, 0.02], [2e-5, 5e-4, 156.25, 0.005], [3e-4, 2e-3, 1.0, 0.05]])
    inputs = random_inputs(jax.random.key(0), 3, 8, min(50, b_cap), sizes, b_cap, scalars)
    rows = cuda_sarah.padded_rows(b_cap)
    kernel = jax.jit(jax.vmap(cuda_sarah.cuda_steps(in_dim, out_dim, rows, defines)))
    ref = jax.jit(jax.vmap(functools.partial(cuda_sarah.reference, sizes)))
    for count in (0, 1, 5, 8):
        counts = jnp.full((3,), count, jnp.int32)
        got, want = kernel(*inputs, counts), ref(*inputs, counts)
        # TF32 products: the parameters' move to 0.2% of itself; v (here mostly its start, plus differences of
        # two close points' gradients, whose TF32 rounding is a large share of them) to 3% of itself
        for g, w, start, tol in zip(got, want, inputs[:3], ("move", "move", "v"), strict=True):
            g, w, start = (np.asarray(a, np.float64) for a in (g, w, start))
            for c in range(3):  # chain by chain: each takes its own scalars
                norm = np.linalg.norm(w[c] - start[c]) if tol == "move" else np.linalg.norm(w[c])
                bound = (2e-3 if tol == "move" else 3e-2) * norm
                assert np.linalg.norm(g[c] - w[c]) <= bound + 1e-7, (tol, count, c)


@pytest.mark.skipif(not ON_GPU, reason="needs a GPU and nvcc")
def test_the_default_build_takes_the_cluster_while_the_pairs_fit_the_card():
    # the default build's launch is the cluster's (the same bits) at 3 chains, and one block's at 140 (more
    # pairs than a card of at most 132 multiprocessors holds at once); the two forced builds differ
    from benchmarks.studies.cuda_sarah_check import random_inputs

    rows = cuda_sarah.padded_rows(71)
    runs = {}
    for chains in (3, 140):
        inputs = random_inputs(jax.random.key(4), chains, 8, 50, SIZES, 71)
        counts = jnp.full((chains,), 8, jnp.int32)
        for d in BUILDS:
            fn = jax.jit(jax.vmap(cuda_sarah.cuda_steps(8, 4, rows, d)))
            runs[chains, d] = np.asarray(fn(*inputs, counts)[0])
    block, cluster, default = BUILDS
    assert not np.array_equal(runs[3, block], runs[3, cluster])
    np.testing.assert_array_equal(runs[3, default], runs[3, cluster])
    np.testing.assert_array_equal(runs[140, default], runs[140, block])


@pytest.mark.skipif(not ON_GPU, reason="needs a GPU and nvcc")
@pytest.mark.parametrize("in_dim, out_dim, rows, used", GRAD_CASES)
def test_the_full_gradient_kernel_matches_its_contract(in_dim, out_dim, rows, used):
    # 500 rows: six chunks of 96, the last of 20 rows, the two past row 300 weighing nothing (skipped);
    # 37 rows: one chunk; one row of 200 used
    sizes = (in_dim, 128, 128, out_dim)
    inputs = _grad_inputs(jax.random.key(2), 3, rows, in_dim, out_dim, used)
    got = jax.jit(jax.vmap(cuda_sarah.cuda_grad(in_dim, out_dim)))(*inputs)
    want = jax.jit(jax.vmap(functools.partial(cuda_sarah.grad_reference, sizes)))(*inputs)
    for c in range(3):  # TF32 products: each chain's gradient to 0.5% of itself
        g, w = np.asarray(got[c], np.float64), np.asarray(want[c], np.float64)
        assert np.linalg.norm(g - w) <= 5e-3 * np.linalg.norm(w)
