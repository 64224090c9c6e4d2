"""Conjugate Gaussian posterior against numpy, grouped statistics and the fixed-capacity buffer."""

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx.data import buffer
from lapsrl_mjx.models import priors
from lapsrl_mjx.posteriors import gaussian


def test_conjugate_update_matches_closed_form():
    rng = np.random.default_rng(0)
    x = rng.normal(0.4, 0.5, 37)
    post = gaussian.posterior(0.2, 1.5, 0.5, len(x), x.sum())
    prec = 1 / 1.5**2 + len(x) / 0.25
    np.testing.assert_allclose(float(post.mean), (0.2 / 1.5**2 + x.sum() / 0.25) / prec, rtol=1e-6)
    np.testing.assert_allclose(float(post.std), prec**-0.5, rtol=1e-6)
    # sequential updates equal one batch update
    p1 = gaussian.posterior(0.2, 1.5, 0.5, 20, x[:20].sum())
    p2 = gaussian.posterior(p1.mean, p1.std, 0.5, 17, x[20:].sum())
    np.testing.assert_allclose(
        [float(p2.mean), float(p2.std)], [float(post.mean), float(post.std)], rtol=1e-5
    )


def test_grouped_stats_masks_padding():
    values = jnp.asarray([1.0, 2.0, 3.0, 100.0])
    groups = jnp.asarray([0, 1, 1, 0])
    mask = jnp.asarray([True, True, True, False])
    count, total = gaussian.grouped_stats(values, groups, mask, 2)
    np.testing.assert_array_equal(np.asarray(count), [1, 2])
    np.testing.assert_array_equal(np.asarray(total), [1, 5])


def test_buffer_add_with_mask_and_overflow():
    buf = buffer.init({"x": jnp.zeros(2), "i": jnp.zeros((), jnp.int32)}, capacity=5)
    rows = {"x": jnp.arange(8.0).reshape(4, 2), "i": jnp.arange(4, dtype=jnp.int32)}
    buf = jax.jit(buffer.add)(buf, rows, jnp.asarray([True, False, True, True]))
    assert int(buf.count) == 3
    np.testing.assert_array_equal(np.asarray(buf.data["i"][:3]), [0, 2, 3])
    buf = buffer.add(buf, rows)  # 4 more rows, only 2 fit
    assert int(buf.count) == 5 and int(buf.overflow) == 2
    np.testing.assert_array_equal(np.asarray(buf.data["i"]), [0, 2, 3, 0, 1])
    np.testing.assert_array_equal(np.asarray(buffer.valid_mask(buf)), [True] * 5)


def test_priors_log_density_and_sampling():
    mix = priors.Mixture((0.3, 0.7), (0.0, 1.0), (0.5, 2.0))
    x = jnp.asarray([-1.0, 0.3, 2.0])
    dens = 0.3 * np.exp(-0.5 * (np.asarray(x) / 0.5) ** 2) / (0.5 * np.sqrt(2 * np.pi))
    dens += 0.7 * np.exp(-0.5 * ((np.asarray(x) - 1) / 2.0) ** 2) / (2.0 * np.sqrt(2 * np.pi))
    np.testing.assert_allclose(np.asarray(priors.log_density_1d(mix, x)), np.log(dens), rtol=1e-5)
    np.testing.assert_allclose(
        float(priors.log_prior(mix, {"a": x[:2], "b": x[2:]})), np.log(dens).sum(), rtol=1e-5
    )
    draws = priors.sample_prior(jax.random.key(0), mix, jnp.zeros(200_000))
    np.testing.assert_allclose(float(draws.mean()), 0.7, atol=0.02)  # 0.3*0 + 0.7*1
    var = 0.3 * 0.25 + 0.7 * 4.0 + 0.3 * 0.7**2 + 0.7 * 0.3**2
    np.testing.assert_allclose(float(draws.var()), var, rtol=0.02)
