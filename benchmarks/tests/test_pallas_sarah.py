"""The Pallas SARAH-LD kernel (interpret mode on the CPU) against the XLA step, and its noise."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.extend.random import threefry_2x32
from jax.flatten_util import ravel_pytree
from programs import assert_moved, assert_same_function

from benchmarks.kernels import pallas_sarah
from lapsrl_mjx.models import dynamics, mlp, priors
from lapsrl_mjx.samplers import sarah_ld


def test_threefry_is_jax_s_and_the_noise_is_standard_normal():
    rng = np.random.default_rng(0)
    k = rng.integers(0, 2**32, size=2, dtype=np.uint32)
    x0, x1 = (jnp.asarray(rng.integers(0, 2**32, size=64, dtype=np.uint32)) for _ in range(2))
    y0, y1 = pallas_sarah.threefry2x32(jnp.uint32(k[0]), jnp.uint32(k[1]), x0, x1)
    want = threefry_2x32((jnp.uint32(k[0]), jnp.uint32(k[1])), jnp.concatenate([x0, x1]))
    np.testing.assert_array_equal(np.concatenate([y0, y1]), np.asarray(want))
    # 2e5 draws: mean and variance within 5 standard errors, tails as a normal's
    z = np.asarray(pallas_sarah.counter_normal(jnp.uint32(k[0]), jnp.uint32(k[1]), 3, jnp.arange(200_000)))
    se = 1.0 / np.sqrt(z.size)
    assert abs(z.mean()) < 5 * se
    assert abs(z.var() - 1.0) < 5 * np.sqrt(2.0) * se
    assert abs(np.mean(np.abs(z) > 1.96) - 0.05) < 0.005
    assert abs(np.mean(z**4) - 3.0) < 0.1


def test_chains_and_steps_get_their_own_noise():
    keys = jax.random.split(jax.random.key(5), 4)
    draws = jax.vmap(lambda k: pallas_sarah.counter_noise(k, jnp.int32(7), (5000,), jnp.float32))(keys)
    corr = np.corrcoef(np.asarray(draws))
    assert np.max(np.abs(corr - np.eye(4))) < 0.08  # independent chains, not one stream repeated
    later = pallas_sarah.counter_noise(keys[0], jnp.int32(8), (5000,), jnp.float32)
    assert abs(np.corrcoef(np.asarray(draws[0]), np.asarray(later))[0, 1]) < 0.08
    again = pallas_sarah.counter_noise(keys[0], jnp.int32(7), (5000,), jnp.float32)
    np.testing.assert_array_equal(np.asarray(again), np.asarray(draws[0]))


@pytest.mark.parametrize("sizes", [(8, 128, 128, 4), (3, 20, 2), (5, 24, 40, 3)])
def test_padded_blocks_round_trip(sizes):
    like = mlp.init(jax.random.key(1), sizes, "normal")
    flat = ravel_pytree(like)[0]
    blocks = pallas_sarah.to_blocks(flat, sizes)
    assert all(s >= pallas_sarah.MIN_PAD and s & (s - 1) == 0 for b in blocks for s in b.shape)
    np.testing.assert_array_equal(np.asarray(pallas_sarah.from_blocks(blocks, sizes)), np.asarray(flat))
    # the flat index of each real entry, as the kernel computes it, addresses that entry
    layers = [layer for layer in pallas_sarah._layout(sizes) for _ in (0, 1)]
    for block, layer, is_bias in zip(blocks, layers, [False, True] * (len(sizes) - 1), strict=True):
        index, real = pallas_sarah._block_index(layer, is_bias)
        np.testing.assert_array_equal(np.asarray(flat)[np.asarray(index)[np.asarray(real)]], block[real])
        assert float(jnp.abs(jnp.where(real, 0.0, block)).max()) == 0.0


SIZES, CAP, STD, PRIOR_STD = (5, 24, 24, 3), 50, 0.5, 0.8


@functools.cache
def _chain_fn(pallas: bool, block: int, n: int, activation: str, design: str = "carries", rows: int = 16):
    """One jitted program per setting; the keys and the number of steps are its arguments (a step more
    or another key reuses the compiled program)."""
    rng = np.random.default_rng(3)
    data = {
        "x": jnp.asarray(rng.normal(size=(CAP, SIZES[0])), jnp.float32),
        "y": jnp.asarray(rng.normal(0, 0.5, size=(CAP, SIZES[-1])), jnp.float32),
    }
    like = mlp.init(jax.random.key(0), SIZES, "normal", std=0.3)
    prior = priors.Gaussian(0.2, PRIOR_STD)  # a non-zero mean: only prior gradients' differences enter
    target = pallas_sarah.MLPTarget(SIZES, activation, STD, PRIOR_STD)
    options = (
        pallas_sarah.sample_options(target, block=block, interpret=True, design=design, rows=rows)
        if pallas
        else {"noise": pallas_sarah.counter_noise}
    )

    def one(key, steps):
        theta, info = sarah_ld.sample(
            key,
            lambda th, r: dynamics.log_likelihood(th, r, STD, activation),
            lambda th: priors.log_prior(prior, th),
            data,
            n,
            like,
            step_size=2e-3,
            num_steps=steps,
            max_steps=400,
            **options,
        )
        return ravel_pytree(theta)[0], info.num_steps, info.grad_evals

    return jax.jit(jax.vmap(one, in_axes=(0, None)))


def _chains(keys, steps, *, pallas, block=8, n=41, activation="tanh", design="carries", rows=16):
    return _chain_fn(pallas, block, n, activation, design, rows)(keys, jnp.int32(steps))


@pytest.mark.parametrize("design", pallas_sarah.DESIGNS)
@pytest.mark.parametrize("chains,block", [(1, 8), (3, 4)])
def test_kernel_follows_the_xla_chain(chains, block, design):
    # 300 steps at n = 41: epochs of m = 7 (a full-gradient step in XLA, six minibatch steps in the
    # kernel, in launches of `block` steps and a shorter last one): the XLA step's chain with the same
    # noise to float32 rounding; one step more, or another key, moves it far beyond that tolerance
    keys = jax.random.split(jax.random.key(11), chains)
    ref = _chains(keys, 300, pallas=False)
    got = _chains(keys, 300, pallas=True, block=block, design=design)
    for g, r, what in zip(got, ref, ("theta", "steps", "grad_evals"), strict=True):
        assert_same_function(g, r, err_msg=what)
    assert bool(jnp.all(jnp.isfinite(got[0])))
    assert_moved(
        _chains(keys, 301, pallas=True, block=block, design=design)[0], ref[0], err_msg="one step more"
    )
    other = jax.random.split(jax.random.key(12), chains)
    assert_moved(
        _chains(other, 300, pallas=True, block=block, design=design)[0], ref[0], err_msg="another key"
    )


@pytest.mark.parametrize("design,rows", [("carries", 16), ("memory", 16), ("memory", 32)])
def test_relu_and_a_chain_shorter_than_an_epoch(design, rows):
    keys = jax.random.split(jax.random.key(2), 2)
    for steps in (5, 60):
        ref = _chains(keys, steps, pallas=False, activation="relu")
        got = _chains(keys, steps, pallas=True, block=16, activation="relu", design=design, rows=rows)
        assert_same_function(got[0], ref[0], err_msg=f"{steps} steps")


def test_bad_options_are_refused():
    target = pallas_sarah.MLPTarget(SIZES, "tanh", STD, PRIOR_STD)
    with pytest.raises(ValueError, match="activation"):
        pallas_sarah.inner(target._replace(activation="silu"))
    with pytest.raises(ValueError, match="precision"):
        pallas_sarah.inner(target, precision="bf16")
    with pytest.raises(ValueError, match="block"):
        pallas_sarah.inner(target, block=0)
    with pytest.raises(ValueError, match="design"):
        pallas_sarah.inner(target, design="registers")
    with pytest.raises(ValueError, match="rows"):
        pallas_sarah.inner(target, design="memory", rows=24)
    with pytest.raises(ValueError, match="layer sizes"):
        pallas_sarah.inner(target._replace(sizes=(4,)))


@pytest.mark.parametrize(
    "precision,design", [("highest", "carries"), ("default", "carries"), ("default", "memory")]
)
def test_the_reacher_sized_chain_lowers_to_triton_for_a_gpu(precision, design):
    # what a GPU would compile, lowered here (no GPU needed): the whole chain of 3 vmapped Reacher-sized
    # MLPs (8 -> 128 -> 128 -> 4, 64 steps a launch) with the kernel compiled, not interpreted; Pallas's
    # Triton lowering refuses arrays whose sizes are not powers of two (a layer left unpadded: 100 wide)
    # and ops it has no rule for. What only Triton's own compiler sees (registers, shared memory) the GPU
    # benchmark finds
    sizes, cap = (8, 128, 128, 4), 500
    target = pallas_sarah.MLPTarget(sizes, "tanh", 0.5, 0.3)
    options = pallas_sarah.sample_options(
        target, block=64, precision=precision, interpret=False, design=design
    )
    data = {"x": jnp.zeros((cap, 8)), "y": jnp.zeros((cap, 4))}
    like = mlp.init(jax.random.key(0), sizes, "normal", std=0.3)

    def one(key):
        theta, _ = sarah_ld.sample(
            key,
            lambda th, r: dynamics.log_likelihood(th, r, 0.5, "tanh"),
            lambda th: priors.log_prior(priors.Gaussian(0.0, 0.3), th),
            data,
            jnp.int32(300),
            like,
            step_size=1e-4,
            num_steps=jnp.int32(1000),
            max_steps=1000,
            **options,
        )
        return theta

    # the card lowered for, named: newer jax asks which GPU (its compute capability) where none is present
    card = jax.sharding.AbstractDevice(device_kind="NVIDIA H100 80GB HBM3", num_cores=132, platform="gpu")
    keys = jax.random.split(jax.random.key(1), 3)
    with jax.sharding.use_abstract_mesh(jax.sharding.AbstractMesh((1,), ("card",), abstract_device=card)):
        traced = jax.jit(jax.vmap(one)).trace(keys)
        text = traced.lower(lowering_platforms=("cuda",)).as_text()
    assert text.count("xla.gpu.triton") == 1 and "sarah_ld_minibatch_steps" in text
    assert "grid_x = 3" in text  # one program per chain
