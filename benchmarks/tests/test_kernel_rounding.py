"""benchmarks/studies/kernel_rounding.py: TF32 rounding as the kernel's, and the emulation reaching the
sampler's gradients only."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks.studies import kernel_rounding
from lapsrl_mjx.agents import model_based
from lapsrl_mjx.models import mlp, mlp_grad


@pytest.fixture
def restored(monkeypatch):
    """The modules that ``kernel_rounding.emulate`` points elsewhere, put back after the test."""
    for name in ("_forward", "_backward", "_weight_grad", "mlp"):
        monkeypatch.setattr(mlp_grad, name, getattr(mlp_grad, name))
    monkeypatch.setattr(model_based, "kernel_options", model_based.kernel_options)


def test_tf32_keeps_ten_mantissa_bits_rounding_ties_away():
    x = jnp.asarray([1.0 + 2.0**-11, 1.0 + 2.0**-12, -(1.0 + 3 * 2.0**-11), 3.0, 0.0], jnp.float32)
    np.testing.assert_array_equal(
        np.asarray(kernel_rounding.tf32(x)), [1.0 + 2.0**-10, 1.0, -(1.0 + 2 * 2.0**-10), 3.0, 0.0]
    )


def test_the_emulation_rounds_the_sampler_s_gradient_and_not_the_model(restored):
    sizes = (8, 128, 128, 4)
    params = mlp.init(jax.random.key(0), sizes)
    flat = jax.flatten_util.ravel_pytree(params)[0][None]
    x, y = jax.random.normal(jax.random.key(1), (40, 8)), jax.random.normal(jax.random.key(2), (40, 4))

    def grad():
        return mlp_grad.gaussian_loglik_grad(flat, x, y, jnp.ones(40), sizes=sizes, std=0.08)[0]

    exact, out = grad(), mlp.apply(params, x, "tanh")
    kernel_rounding.emulate()
    rounded = grad()
    rel = float(jnp.linalg.norm(rounded - exact) / jnp.linalg.norm(exact))
    assert 1e-5 < rel < 1e-2  # TF32's rounding, not float32's and not a different gradient
    np.testing.assert_array_equal(np.asarray(mlp.apply(params, x, "tanh")), np.asarray(out))
    assert mlp.ACTIVATIONS["tanh"] is jnp.tanh


def test_the_tanh_scale_shrinks_the_sampler_s_activations_only(restored):
    z = jnp.asarray([0.3, -1.2, 2.5], jnp.float32)
    kernel_rounding.emulate(1 - 2.0**-11)
    got = np.asarray(mlp_grad.mlp.ACTIVATIONS["tanh"](z))
    np.testing.assert_array_equal(got, np.asarray(kernel_rounding.tf32(jnp.tanh(z) * (1 - 2.0**-11))))
    assert not np.array_equal(got, np.asarray(kernel_rounding.tf32(jnp.tanh(z))))
    assert mlp.ACTIVATIONS["tanh"] is jnp.tanh


def test_a_tanh_scale_out_of_range_is_refused():
    assert kernel_rounding.main(["--tanh-scale", "3", "run", "sweeps/reacher.toml"]) == 2
    assert kernel_rounding.main(["--tanh-scale", "0.9"]) == 2


def test_the_emulation_s_contract_errors_are_tf32_s_and_grow_with_the_steps(restored, capsys):
    one, eight = kernel_rounding.contract_errors((1, 8))
    assert 1e-4 < one["v"] < eight["v"] < 1e-1  # TF32's rounding (not float32's), accumulating in v
    assert 1e-6 < one["move"] < eight["move"] < 1e-2
    assert kernel_rounding.main(["contract"]) == 0 and "| 8 |" in capsys.readouterr().out
