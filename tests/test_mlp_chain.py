"""benchmarks/studies/mlp_chain.py: its --per-chain layout (each chain its own buffer and n, as an
experiment's seeds) runs the same chains as the shared one."""

import importlib.util
import json
import sys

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
