"""Determinism: a sweep run twice gives identical metrics; another chunk size the same decisions.

Another chunk size compiles another program (a scan of another length), so XLA may order float
operations differently: values may differ by float32 rounding (relative 1e-7 per operation). We allow
rtol 1e-5 on the sampled means, 100 roundings' worth over a few hundred Langevin steps that contract
(the chain forgets earlier rounding at rate h * lambda per step), and require decisions (the arm
played every episode, hence the regret) to be equal.
"""

import numpy as np
from conftest import ROOT

from lapsrl_mjx import runner, sweeps
from lapsrl_mjx.experiments import bandit


def _run(chunk, variant="lapsrl_bimodal"):
    sw = sweeps.load(ROOT / "sweeps/bandit.toml", ["episodes=6", "max_steps=200"], only=[variant])
    cfg = sw.variants[variant]
    return runner.run_variant(
        bandit.EXPERIMENT, cfg, seeds=4, base_seed=11, episodes=6, chunk=chunk, ckpt_dir=None
    ).metrics


def test_same_sweep_twice_is_identical_and_chunk_size_keeps_decisions():
    a, b, c = _run(2), _run(2), _run(3)
    assert a.keys() == b.keys() == c.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    np.testing.assert_array_equal(a["arm"], c["arm"])
    np.testing.assert_array_equal(a["regret"], c["regret"])
    np.testing.assert_array_equal(a["langevin_steps"], c["langevin_steps"])
    np.testing.assert_allclose(a["theta"], c["theta"], rtol=1e-5, atol=1e-6)
