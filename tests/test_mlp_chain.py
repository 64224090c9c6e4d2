"""benchmarks/studies/mlp_chain.py: its --per-chain layout (each chain its own buffer and n, as an
experiment's seeds) and its --draws run the same chains as the shared, step-by-step one; --fastest-of
names the fastest row's settings of a gradient the sampler offers."""

import importlib.util
import json
import sys

import pytest
from conftest import ROOT
from programs import assert_moved, assert_same_function

sys.path.insert(0, str(ROOT / "benchmarks" / "studies"))
_spec = importlib.util.spec_from_file_location("mlp_chain", ROOT / "benchmarks" / "studies" / "mlp_chain.py")
mlp_chain = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mlp_chain)


def _rows(tmp_path, name, *extra):
    out = tmp_path / f"{name}.json"
    args = ["--chains", "2", "--n", "50", "--grad-block", "500", "--fused", "0", "--repeats", "1"]
    mlp_chain.main([*args, "--out", str(out), *extra])
    return json.loads(out.read_text())["rows"]


def test_per_chain_buffers_run_the_same_chains(tmp_path, capsys):
    shared = _rows(tmp_path, "shared", "--steps", "20")
    own = _rows(tmp_path, "own", "--steps", "20", "--per-chain")
    longer = _rows(tmp_path, "longer", "--steps", "21", "--per-chain")
    assert [r["per_chain"] for r in shared + own] == [False, True]
    assert_same_function(own[0]["checksum"], shared[0]["checksum"], err_msg="per chain against shared")
    assert_moved(longer[0]["checksum"], own[0]["checksum"], err_msg="one step more")
    assert "autodiff (default), per chain | 2 | 50 |" in capsys.readouterr().out


def test_block_draws_run_the_same_chains(tmp_path):
    # the bench's --draws rows (an unrolled block's rows and noise at once) are the step-by-step chains
    extra = ["--steps", "20", "--unroll", "4", "--draws", "step", "block", "--per-chain"]
    rows = _rows(tmp_path, "draws", *extra)
    assert [r["draws"] for r in rows] == ["step", "block"]
    assert_same_function(rows[1]["checksum"], rows[0]["checksum"], err_msg="block draws against step draws")


def test_fastest_sets_name_the_fastest_rows_settings(tmp_path, capsys):
    rows = [
        # the fastest, but not a gradient the sampler offers (sampler.kernel "manual" is removed): skipped
        {"grad": "manual", "precision": "default", "draws": "step", "chains": 200, "us_per_step": 280.0},
        {
            "grad": "manual_difference",
            "precision": "tf32",
            "draws": "block",
            "chains": 200,
            "us_per_step": 300.0,
        },
        {"grad": "autodiff", "precision": "default", "draws": "step", "chains": 50, "us_per_step": 100.0},
        {"grad": "pallas", "precision": "default", "chains": 200, "error": "refused"},
    ]
    want = ["sampler.kernel=manual_difference", "model.precision=tf32", "sampler.draws=block"]
    assert mlp_chain.fastest_sets(rows, 200) == want
    assert mlp_chain.fastest_sets(rows, 50)[0] == "sampler.kernel=xla"
    path = tmp_path / "rows.json"
    path.write_text(json.dumps({"rows": rows}))
    mlp_chain.main(["--fastest-of", str(path), "--chains", "200"])
    assert capsys.readouterr().out.split() == [w for x in want for w in ("--set", x)]
    with pytest.raises(ValueError, match="no timed row at 100 chains"):
        mlp_chain.fastest_sets(rows, 100)


def test_the_hand_written_full_gradient_is_the_likelihood_s_gradient(monkeypatch, tmp_path, capsys):
    # --full-grad manual: the epochs' full gradients by models/mlp_grad.py under jax.grad's minibatch steps
    # (as under a kernel's steps in the sweep): the sampler is handed the gradient of the chain's
    # log-likelihood sum, and runs the chains of jax.grad's own full gradients
    import jax
    import jax.numpy as jnp
    import numpy as np
    from jax.flatten_util import ravel_pytree

    from lapsrl_mjx.models import mlp, priors

    seen = []
    sample = mlp_chain.sarah_ld.sample

    def spy(*args, **kwargs):
        seen.append(kwargs["loglik_grad"])
        return sample(*args, **kwargs)

    monkeypatch.setattr(mlp_chain.sarah_ld, "sample", spy)
    extra = ["--steps", "20", "--per-chain", "--precision", "highest"]
    own = _rows(tmp_path, "own", *extra)
    manual = _rows(tmp_path, "manual", *extra, "--full-grad", "manual")
    assert seen[0] is None and seen[-1] is not None
    assert [r["full_grad"] for r in own + manual] == ["own", "manual"]
    assert_same_function(manual[0]["checksum"], own[0]["checksum"], err_msg="hand-written full gradients")
    assert "full gradient manual" in capsys.readouterr().out

    sizes = (mlp_chain.IN, mlp_chain.HIDDEN, mlp_chain.HIDDEN, mlp_chain.OUT)
    theta = mlp.init(jax.random.key(2), sizes, "normal", std=0.3)
    flat, unravel = ravel_pytree(theta)
    rows = {"x": jax.random.normal(jax.random.key(3), (9, sizes[0])), "y": jnp.zeros((9, sizes[-1]))}
    w = jnp.linspace(0.0, 1.0, 9)

    def loglik_sum(f):
        mean = mlp.apply(unravel(f), rows["x"], precision="highest")
        return jnp.sum(w * jnp.sum(priors.normal_log_density(rows["y"], mean, 0.5), axis=-1))

    want = jax.grad(loglik_sum)(flat)
    got = seen[-1](flat[None], rows, w)[0]
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4 * float(jnp.abs(want).max()))
