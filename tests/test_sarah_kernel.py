"""SARAH-LD's kernel (init / step / build_kernel), its unrolled epoch loop and block-prefix full gradients.

The model has a data-dependent Hessian (a Poisson-like rate ``exp(theta . x)``), so the minibatch
difference does not cancel and a wrong minibatch draw or recursion changes the chain.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from programs import assert_moved, assert_same_function

from lapsrl_mjx.models import priors
from lapsrl_mjx.samplers import sarah_ld

CAP = 40


def ll(theta, x):
    eta = theta["w"] @ x["x"] + theta["b"]
    return x["y"] * eta - jnp.exp(eta)


def log_prior(theta):
    return priors.log_prior(priors.Gaussian(0.0, 1.0), theta)


def _data(seed=0, garbage=0.0):
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 0.5, (CAP, 3)).astype(np.float32)
    y = rng.poisson(1.0, CAP).astype(np.float32)
    return {"x": jnp.asarray(x), "y": jnp.asarray(y)}


THETA0 = {"w": jnp.asarray([0.1, -0.2, 0.3], jnp.float32), "b": jnp.asarray(0.05, jnp.float32)}


def _sample_eager(key, n, steps, **kw):
    return sarah_ld.sample(
        key, ll, log_prior, _data(), n, THETA0, step_size=0.05, num_steps=steps, max_steps=64, **kw
    )


_sample = jax.jit(_sample_eager, static_argnames=("grad_block", "epoch_length", "unroll", "draws"))


def test_stepping_the_kernel_equals_sample():
    key, n, steps = jax.random.key(3), 23, 37  # m = 5: 8 epochs, the last one cut short
    kernel = sarah_ld.build_kernel(ll, log_prior, THETA0)
    ctx = kernel.context(_data(), n, 0.05)
    state = jax.jit(lambda s: jax.lax.fori_loop(0, steps, lambda _, s: kernel.step(key, s, ctx), s))(
        sarah_ld.init(THETA0)
    )
    ref, info = _sample(key, n, steps)
    assert int(state.step) == steps == int(info.num_steps)
    got = kernel.position(state)
    for leaf in ("w", "b"):
        np.testing.assert_allclose(np.asarray(got[leaf]), np.asarray(ref[leaf]), rtol=2e-6, atol=1e-7)
    # another key gives another chain: the key is used
    other, _ = _sample(jax.random.key(4), n, steps)
    assert not np.allclose(np.asarray(other["w"]), np.asarray(ref["w"]))


def _vmapped(keys, ns, steps, **kw):
    """Chains with their own key, n and step count, vmapped together and jitted."""
    return jax.jit(jax.vmap(lambda k, n, s: _sample_eager(k, n, s, **kw)))(keys, ns, steps)


def test_unrolled_epochs_equal_one_step_per_iteration_under_vmap():
    # m = 2, 4, 5, 7 (n = 3, 10, 23, 40): epochs shorter and longer than the unroll, totals that cut
    # an epoch short; with the unroll 3 every epoch has a remainder run one step per iteration
    ns = jnp.asarray([3, 10, 23, 40], jnp.int32)
    steps = jnp.asarray([64, 50, 17, 61], jnp.float32)
    keys = jax.random.split(jax.random.key(1), 4)

    a, ia = _vmapped(keys, ns, steps, unroll=1)
    for unroll in (3, 8):
        b, ib = _vmapped(keys, ns, steps, unroll=unroll)
        for leaf in ("w", "b"):  # another program: the same chains to float32 rounding
            assert_same_function(b[leaf], a[leaf], err_msg=f"unroll {unroll} {leaf}")
        assert_same_function(ib.num_steps, ia.num_steps)
    # an unroll that skipped or repeated a step would move the chain far beyond that tolerance
    c, _ = _vmapped(keys, ns, steps + 1, unroll=3)
    assert_moved(c["w"], a["w"])
    for bad, match in ((0, "unroll must be"), (2.0, "unroll must be")):
        with pytest.raises(ValueError, match=match):
            _sample_eager(keys[0], 3, 4, unroll=bad)


def test_block_draws_are_the_step_draws_under_vmap():
    # an unrolled block that draws its minibatch rows and noise before its steps takes the same random
    # numbers as step-by-step draws: the same chains; with the unroll 3, epochs (m = 2, 4, 5, 7) with no
    # block, one or two blocks, and remainders of one or two steps
    ns = jnp.asarray([3, 10, 23, 40], jnp.int32)
    steps = jnp.asarray([64, 50, 17, 61], jnp.float32)
    keys = jax.random.split(jax.random.key(2), 4)
    a, ia = _vmapped(keys, ns, steps, unroll=3)
    b, ib = _vmapped(keys, ns, steps, unroll=3, draws="block")
    for leaf in ("w", "b"):
        assert_same_function(b[leaf], a[leaf], err_msg=f"block {leaf}")
    assert_same_function(ib.num_steps, ia.num_steps)
    # a block that reused one step's rows or noise for the others, or shifted them by a step, moves the
    # chain far beyond the tolerance, as another key does
    kernel = sarah_ld.build_kernel(ll, log_prior, THETA0)
    ctx = kernel.context(_data(), 40, 0.05)
    key = jax.random.key(5)
    assert_moved(kernel.noise(key, 4, ctx), kernel.noise(key, 3, ctx))
    assert_moved(kernel.minibatch(key, 4, ctx)["x"], kernel.minibatch(key, 3, ctx)["x"])
    c, _ = _vmapped(jax.random.split(jax.random.key(3), 4), ns, steps, unroll=3, draws="block")
    assert_moved(c["w"], a["w"])
    for bad in ("epoch", "block_rows"):  # "block_rows" (the rows by block, the noise by step): removed
        with pytest.raises(ValueError, match="draws must be one of"):
            _sample_eager(keys[0], 3, 4, draws=bad)


def test_block_prefix_gradient_equals_the_masked_full_gradient():
    data = _data()
    # padding beyond n = 25 holds values that would change the gradient if summed
    dirty = {"x": data["x"].at[25:].set(2.0), "y": data["y"].at[25:].set(9.0)}
    state = sarah_ld.init(THETA0)

    def grad_fn(block):
        kern = sarah_ld.build_kernel(ll, log_prior, THETA0, grad_block=block)
        return jax.jit(lambda d, n: kern.full_gradient(state, kern.context(d, n, 0.1)))

    ref = grad_fn(None)
    for block in (7, 64):  # 7 does not divide the capacity; 64 exceeds it
        got_fn = grad_fn(block)
        for n in (0, 1, 7, 25, CAP):
            want = ref(data, n)
            np.testing.assert_allclose(np.asarray(got_fn(data, n)), np.asarray(want), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(
            np.asarray(got_fn(dirty, 25)), np.asarray(ref(data, 25)), rtol=1e-5, atol=1e-6
        )
    assert not np.allclose(np.asarray(ref(dirty, 26)), np.asarray(ref(data, 26)))  # the padding matters

    # whole chains with blocks stay within float32 rounding
    a, _ = _sample(jax.random.key(1), 30, 64)
    b, _ = _sample(jax.random.key(1), 30, 64, grad_block=8)
    np.testing.assert_allclose(np.asarray(a["w"]), np.asarray(b["w"]), rtol=1e-4, atol=1e-5)


def test_shared_epoch_length_sets_m():
    key = jax.random.key(2)
    _, info = _sample(key, 23, 60, epoch_length=10)  # 6 epochs of n = 23 grads, 54 inner steps of 2B
    assert int(info.grad_evals) == 6 * 23 + 2 * 54 * 5
