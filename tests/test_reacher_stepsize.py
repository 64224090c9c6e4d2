"""benchmarks/studies/reacher_stepsize.py: the NLL-to-residual conversion of part ``noise`` against the
model's own log-likelihood, on targets with known residuals."""

import importlib.util
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import ROOT

from lapsrl_mjx.envs import reacher_model
from lapsrl_mjx.models import dynamics, mlp

_path = ROOT / "benchmarks" / "studies" / "reacher_stepsize.py"
_spec = importlib.util.spec_from_file_location("reacher_stepsize", _path)
reacher_stepsize = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(reacher_stepsize)


def test_nll_residual_inverts_the_likelihood():
    # rows whose targets sit a known residual from the network's output: the mean NLL at std 0.5,
    # converted back, gives the RMS residual of the rows
    theta = dynamics.init_like((reacher_model.IN_DIM, 8, reacher_model.OUT_DIM))
    theta = jax.tree.map(lambda x: 0.1 * jnp.ones_like(x), theta)
    x = jax.random.normal(jax.random.key(0), (64, reacher_model.IN_DIM))
    mean = jax.vmap(lambda r: mlp.apply(theta, r, "tanh"))(x)
    res = 0.07 * jax.random.normal(jax.random.key(1), mean.shape)
    rows = {"x": x, "y": mean + res}
    nll = float(dynamics.mean_nll(theta, rows, 64, 0.5, "tanh"))
    rms = float(jnp.sqrt(jnp.mean(res**2)))
    assert reacher_stepsize.nll_residual(nll) == pytest.approx(rms, rel=1e-4)
    # a perfect fit is the NLL's constant; below it the residual is 0, not a math error
    c = 4 * (math.log(0.5) + 0.5 * math.log(2 * math.pi))
    assert reacher_stepsize.nll_residual(c) == 0.0
    assert reacher_stepsize.nll_residual(c - 1.0) == 0.0
    assert np.isclose(reacher_stepsize.nll_residual(c + 2.0), 0.5)  # sum z^2 / 2 = 2 over 4 targets
