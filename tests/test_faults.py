"""Faults: an unreadable newest checkpoint falls back to the newest good one, bit-identical results."""

import numpy as np
import pytest
from conftest import ROOT

from lapsrl_mjx import runner, sweeps
from lapsrl_mjx.experiments import bandit


def _cfg():
    sw = sweeps.load(ROOT / "sweeps/bandit.toml", ["episodes=6", "max_steps=300"], only=["lapsrl_gaussian"])
    return sw.variants["lapsrl_gaussian"]


def _run(ckpt_dir, **kw):
    return runner.run_variant(
        bandit.EXPERIMENT, _cfg(), seeds=2, base_seed=3, episodes=6, chunk=2, ckpt_dir=ckpt_dir, **kw
    )


def _largest(folder):
    files = [p for p in folder.rglob("*") if p.is_file()]
    return max(files, key=lambda p: p.stat().st_size)


def _truncate_carry(step_dir):  # a half-written array file (the disk filled mid-save)
    f = _largest(step_dir / "carry" / "d")
    with open(f, "r+b") as fh:
        fh.truncate(f.stat().st_size // 2)


def _drop_carry_manifest(step_dir):  # a file missing from the step folder (a copy cut short)
    (step_dir / "carry" / "manifest.ocdbt").unlink()


def _truncate_meta(step_dir):
    f = step_dir / "meta" / "metadata"
    f.write_bytes(f.read_bytes()[:10])


# Reading a damaged checkpoint on purpose can leave an orbax background thread that schedules a callback
# on its asyncio loop after the loop closed ("Event loop is closed", raised outside the test, as pytest's
# unraisable-exception warning); the test's own assertions are the run's output and its warning line
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
@pytest.mark.parametrize("corrupt", [_truncate_carry, _drop_carry_manifest, _truncate_meta])
def test_unreadable_newest_checkpoint_falls_back_with_one_warning(tmp_path, capfd, corrupt):
    ref = _run(None).metrics
    ck = tmp_path / "ck"
    _run(ck, stop_after_chunks=2)  # steps 2 and 4 saved
    assert sorted(p.name for p in ck.iterdir() if p.name.isdigit()) == ["2", "4"]
    corrupt(ck / "4")
    capfd.readouterr()
    res = _run(ck, resume=True)
    err = [ln for ln in capfd.readouterr().err.splitlines() if "warning" in ln]
    assert len(err) == 1, err
    assert f"{ck.absolute() / '4'} (" in err[0] and f"resuming from {ck.absolute() / '2'}" in err[0], err
    assert res.resumed_from == 2
    assert ref.keys() == res.metrics.keys()
    for k in ref:
        np.testing.assert_array_equal(res.metrics[k], ref[k], err_msg=k)
    # the rewritten step 4 and the final step read back: a second resume has nothing left to do
    again = _run(ck, resume=True)
    assert again.resumed_from == 6
    for k in ref:
        np.testing.assert_array_equal(again.metrics[k], ref[k], err_msg=k)
