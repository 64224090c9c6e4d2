"""`run --time-limit`: a run stops after the chunk that passes its deadline, writes what it did as a
partial result, and `--resume` continues it to the same metrics as an uninterrupted run."""

import json

import numpy as np
from conftest import ROOT, run_cli

SMALL = ["--set", "episodes=6", "--set", "chunk=2", "--set", "max_steps=300", "--seeds", "3"]


def _metrics(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def test_time_limit_stops_writes_partial_and_resume_completes(tmp_path):
    sweep = str(ROOT / "sweeps/bandit.toml")
    common = ["run", sweep, *SMALL, "--variants", "lapsrl_gaussian,psrl", "--quiet", "--no-report"]
    ref = run_cli(*common, "--out", str(tmp_path / "ref"), "--checkpoints", str(tmp_path / "ck_ref"))
    assert ref.returncode == 0, ref.stderr
    # a limit that has passed before the first chunk ends: one chunk of the first variant named, then
    # stop; psrl is not started
    part = run_cli(
        *common, "--out", str(tmp_path / "r"), "--checkpoints", str(tmp_path / "ck"), "--time-limit", "0"
    )
    assert part.returncode == 0, part.stderr
    assert "lapsrl_gaussian: stopped at 2/6 episodes (time limit)" in part.stderr
    summary = json.loads((tmp_path / "r/bandit/lapsrl_gaussian/summary.json").read_text())
    assert summary["episodes_done"] == 2 and summary["episodes"] == 6
    assert _metrics(tmp_path / "r/bandit/lapsrl_gaussian/metrics.npz")["regret"].shape == (3, 2)
    assert not (tmp_path / "r/bandit/psrl").exists()
    rep = run_cli("report", str(tmp_path / "r/bandit"))
    assert rep.returncode == 0, rep.stderr
    head = (tmp_path / "r/bandit/summary.md").read_text().splitlines()[2]
    assert "6 episodes (stopped early: lapsrl_gaussian after 2 of 6)" in head, head
    done = run_cli(*common, "--out", str(tmp_path / "r"), "--checkpoints", str(tmp_path / "ck"), "--resume")
    assert done.returncode == 0, done.stderr
    for variant in ("lapsrl_gaussian", "psrl"):
        a = _metrics(tmp_path / f"ref/bandit/{variant}/metrics.npz")
        b = _metrics(tmp_path / f"r/bandit/{variant}/metrics.npz")
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{variant}.{k}")
