"""The shared MLP: initialisers give the distributions they name, apply equals a numpy forward pass."""

import jax
import numpy as np
import pytest

from lapsrl_mjx.models import mlp


def test_torch_init_bounds_and_spread():
    params = mlp.init(jax.random.key(0), (64, 256, 3), "torch")
    for layer, fan_in in zip(params, (64, 256), strict=True):
        bound = 1.0 / np.sqrt(fan_in)
        w, b = np.asarray(layer.w), np.asarray(layer.b)
        assert np.abs(w).max() <= bound and np.abs(b).max() <= bound
        # uniform on [-bound, bound] has std bound / sqrt(3)
        assert abs(w.std() - bound / np.sqrt(3)) < 0.05 * bound


def test_orthogonal_init_columns_orthonormal_times_gain():
    params = mlp.init(jax.random.key(1), (8, 64, 64, 1), "orthogonal", gains=(2**0.5, 2**0.5, 0.01))
    w = np.asarray(params[1].w)
    np.testing.assert_allclose(w.T @ w, 2.0 * np.eye(64), atol=1e-4)
    w_last = np.asarray(params[2].w)
    np.testing.assert_allclose(np.linalg.norm(w_last), 0.01, rtol=1e-4)
    assert all(np.all(np.asarray(layer.b) == 0) for layer in params)


def test_normal_init_std():
    params = mlp.init(jax.random.key(2), (8, 128, 128, 6), "normal", std=0.1)
    flat = np.concatenate([np.ravel(leaf) for leaf in jax.tree.leaves(params)])
    assert flat.size == mlp.num_params(params) == 8 * 128 + 128 + 128 * 128 + 128 + 128 * 6 + 6
    assert abs(flat.std() - 0.1) < 0.003 and abs(flat.mean()) < 0.003


def test_apply_matches_numpy_forward_pass():
    params = mlp.init(jax.random.key(3), (5, 7, 4, 2), "torch")
    x = np.random.default_rng(0).normal(size=(3, 5)).astype(np.float32)
    h = x
    for i, layer in enumerate(params):
        h = h @ np.asarray(layer.w) + np.asarray(layer.b)
        if i < len(params) - 1:
            h = np.maximum(h, 0.0)
    np.testing.assert_allclose(mlp.apply(params, x, "relu"), h, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(mlp.apply(params, x, "relu", final="tanh"), np.tanh(h), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("sizes,scheme", [((4,), "torch"), ((4, 0), "torch"), ((4, 2), "xavier")])
def test_bad_arguments_are_refused(sizes, scheme):
    with pytest.raises(ValueError):
        mlp.init(jax.random.key(0), sizes, scheme)
