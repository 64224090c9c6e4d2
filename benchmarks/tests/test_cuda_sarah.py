"""The CUDA kernel's driver and contract (benchmarks/kernels/cuda_sarah.py): on the CPU, ``inner`` driven
by the contract's XLA form runs the XLA step's chain; on a GPU (with nvcc), the kernel matches it."""

import functools
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks.kernels import cuda_sarah
from benchmarks.kernels.pallas_sarah import MLPTarget
from lapsrl_mjx.models import mlp, mlp_grad, priors
from lapsrl_mjx.samplers import sarah_ld

SIZES = (8, 128, 128, 4)
TARGET = MLPTarget(SIZES, "tanh", 0.5, 0.3)


def _chain(steps_fn=None, block=3, num_steps=23, n=60):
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

    if steps_fn is None:
        opts = {
            "loglik_grad_difference": mlp_grad.loglik_grad_fn(
                SIZES, 0.5, "tanh", "highest", signs=(1.0, -1.0)
            )
        }
    else:
        opts = cuda_sarah.sample_options(TARGET, block=block, steps_fn=steps_fn)
    theta, info = sarah_ld.sample(
        jax.random.key(3),
        ll,
        lambda th: priors.log_prior(priors.Gaussian(0.0, 0.3), th),
        data,
        n,
        like,
        step_size=1e-3,
        num_steps=num_steps,
        max_steps=num_steps,
        **opts,
    )
    return np.concatenate([np.ravel(a) for a in jax.tree.leaves(theta)]), like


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


def test_a_wrong_slot_order_is_caught():
    # the driver's odd/even slot choice matters: swapping the kernel's slots changes the chain
    def swapped(*args):
        t0, t1, v = cuda_sarah.reference(SIZES, *args)
        return t1, t0, v

    xla, _ = _chain()
    bad, _ = _chain(swapped)
    assert np.abs(bad - xla).max() > 1e-4


def test_targets_the_kernel_cannot_run_are_refused():
    with pytest.raises(ValueError, match="128"):
        cuda_sarah.check_target(MLPTarget((8, 64, 64, 4), "tanh", 0.5, 0.3))
    with pytest.raises(ValueError, match="outputs"):
        cuda_sarah.check_target(MLPTarget((8, 128, 128, 9), "tanh", 0.5, 0.3))
    with pytest.raises(ValueError, match="tanh"):
        cuda_sarah.check_target(MLPTarget(SIZES, "relu", 0.5, 0.3))
    with pytest.raises(ValueError, match="rows"):
        cuda_sarah.build(8, 4, 72)


@pytest.mark.skipif(
    jax.default_backend() != "gpu" or shutil.which("nvcc") is None, reason="needs a GPU and nvcc"
)
def test_the_kernel_matches_its_contract():
    from benchmarks.studies.cuda_sarah_check import B_CAP, random_inputs

    inputs = random_inputs(jax.random.key(0), 3, 8, 50)
    kernel = jax.jit(jax.vmap(cuda_sarah.cuda_steps(8, 4, cuda_sarah.padded_rows(B_CAP))))
    ref = jax.jit(jax.vmap(functools.partial(cuda_sarah.reference, SIZES)))
    for count in (0, 1, 5, 8):
        counts = jnp.full((3,), count, jnp.int32)
        got, want = kernel(*inputs, counts), ref(*inputs, counts)
        # TF32 products: the parameters' move to 0.2% of itself; v (here mostly its start, plus differences of
        # two close points' gradients, whose TF32 rounding is a large share of them) to 3% of itself
        for g, w, start, tol in zip(got, want, inputs[:3], ("move", "move", "v"), strict=True):
            g, w, start = (np.asarray(a, np.float64) for a in (g, w, start))
            bound = 2e-3 * np.linalg.norm(w - start) if tol == "move" else 3e-2 * np.linalg.norm(w)
            assert np.linalg.norm(g - w) <= bound + 1e-7
