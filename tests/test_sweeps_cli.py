"""Sweep validation (one-line errors naming file and key, exit 2, nothing written) and the CLI end to end."""

import fcntl
import json
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT, run_cli

from lapsrl_mjx import sweeps

GOOD = (ROOT / "sweeps/bandit.toml").read_text()


@pytest.mark.parametrize(
    "edit,key,words",
    [
        (lambda s: "bogus = 1\n" + s, "bogus", "unknown top-level key"),
        (lambda s: s.replace("seeds = 50", 'seeds = "fifty"'), "seeds", "expected int"),
        (lambda s: s.replace("seeds = 50", "seeds = 0"), "seeds", "must be in"),
        (
            lambda s: s.replace("pulls_per_episode = 20", "pulls_per_episode = 2.5"),
            "pulls_per_episode",
            "expected int",
        ),
        (lambda s: s.replace('agent = "psrl"', 'agent = "ucb"'), "agent", "must be one of"),
        (lambda s: s.replace("alpha_per_n = 0.25", "alpha_per_n = -1.0"), "alpha_per_n", "must be in"),
        (
            lambda s: s.replace('kind = "mixture"', 'kind = "mixture"\nmixture_wieght = 0.3'),
            "mixture_wieght",
            "unknown key",
        ),
        (
            lambda s: s.replace('experiment = "bandit"', 'experiment = "pong"'),
            "experiment",
            "unknown experiment",
        ),
        (
            lambda s: s.replace(
                '[variants.psrl]\nagent = "psrl"', '[variants.psrl]\nagent = "psrl"\nprior = "mixture"'
            ),
            "variants.psrl",
            "conjugate prior",
        ),
    ],
)
def test_bad_sweep_rejected_with_one_line_and_nothing_written(tmp_path, cli, edit, key, words):
    bad = tmp_path / "bad.toml"
    bad.write_text(edit(GOOD))
    proc = cli("run", bad, "--out", tmp_path / "res", "--checkpoints", tmp_path / "ck")
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert str(bad) in err and key in err and words in err, err
    assert not (tmp_path / "res").exists() and not (tmp_path / "ck").exists()


def test_bad_override_rejected(tmp_path, cli):
    proc = cli("run", "sweeps/bandit.toml", "--set", "variants.nosuch.prior_std=2", "--out", tmp_path / "r")
    assert proc.returncode == 2 and "nosuch" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    with pytest.raises(sweeps.SweepError, match="max_steps"):
        sweeps.load(ROOT / "sweeps/bandit.toml", ["max_steps=0"])


def test_overrides_apply():
    sw = sweeps.load(ROOT / "sweeps/bandit.toml", ["seeds=3", "prior_std=2", "variants.psrl.prior_std=3"])
    assert sw.seeds == 3
    assert sw.variants["psrl"].prior.std == 3.0 and sw.variants["lapsrl_gaussian"].prior.std == 2.0
    assert all(v.episodes == sw.episodes for v in sw.variants.values())


def test_help_names_the_commands(cli):
    proc = cli("--help")
    assert proc.returncode == 0
    for word in ("run", "report", "reproduce", "record", "list", "--resume", "--set"):
        assert word in proc.stdout


def test_run_and_report_end_to_end(tmp_path, cli):
    out, ck = tmp_path / "res", tmp_path / "ck"
    proc = cli(
        "run",
        "sweeps/bandit.toml",
        "--seeds",
        "2",
        "--set",
        "episodes=3",
        "--set",
        "max_steps=200",
        "--out",
        out,
        "--checkpoints",
        ck,
        check=True,
    )
    assert "| psrl |" in proc.stdout and "| lapsrl_bimodal |" in proc.stdout
    for name in ("psrl", "lapsrl_gaussian", "lapsrl_bimodal"):
        with np.load(out / "bandit" / name / "metrics.npz") as z:
            assert z["regret"].shape == (2, 3)
        s = json.loads((out / "bandit" / name / "summary.json").read_text())
        assert s["seeds"] == 2 and s["versions"]["jax"] and s["device"]["platform"] == "cpu"
        assert (ck / "bandit" / name / "3").is_dir()
    (out / "bandit" / "bandit.png").unlink()
    rep = cli("report", out / "bandit", check=True)
    assert (out / "bandit" / "bandit.png").stat().st_size > 10_000
    assert (out / "bandit" / "bandit.pdf").exists() and "final cumulative regret" in rep.stdout
    missing = cli("report", tmp_path / "nothing")
    assert missing.returncode == 2 and "sweep.json" in missing.stderr


def test_variants_run_separately_share_one_report(tmp_path, cli):
    common = ["--seeds", "2", "--set", "episodes=2", "--set", "max_steps=100", "--out", tmp_path / "r"]
    # the file's second variant first, then its first one (twice): the record lists them in the file's order
    cli("run", "sweeps/bandit.toml", "--variants", "lapsrl_gaussian", *common, "--no-checkpoints", check=True)
    proc = cli("run", "sweeps/bandit.toml", "--variants", "psrl", *common, "--no-checkpoints", check=True)
    assert "| psrl |" in proc.stdout and "| lapsrl_gaussian |" in proc.stdout
    cli("run", "sweeps/bandit.toml", "--variants", "psrl", *common, "--no-checkpoints", check=True)
    listed = json.loads((tmp_path / "r" / "bandit" / "sweep.json").read_text())["variants"]
    assert list(listed) == ["psrl", "lapsrl_gaussian"]
    # another seed count starts a new record: the old variant is no longer listed
    common[1] = "3"
    proc = cli("run", "sweeps/bandit.toml", "--variants", "psrl", *common, "--no-checkpoints", check=True)
    assert "| psrl |" in proc.stdout and "| lapsrl_gaussian |" not in proc.stdout


# The child announces that it is about to take the lock: fcntl.flock is wrapped to write a file first.
AT_LOCK = """
import fcntl, sys
from pathlib import Path
signal, real = Path(sys.argv[1]), fcntl.flock
def flock(fd, op):
    if op & fcntl.LOCK_EX:
        signal.write_text("at the lock")
    return real(fd, op)
fcntl.flock = flock
from lapsrl_mjx import cli
sys.exit(cli.main(sys.argv[2:]))
"""


def test_sweep_record_update_waits_for_the_lock(tmp_path):
    """Runs of different --variants into one results folder may end together: the read-merge-write of
    sweep.json holds an exclusive lock, so a run finishing while another holds it waits, then merges."""
    out = tmp_path / "r" / "bandit"
    common = ["--seeds", "2", "--set", "episodes=2", "--set", "max_steps=100", "--out", tmp_path / "r"]
    run_cli("run", "sweeps/bandit.toml", "--variants", "psrl", *common, "--no-checkpoints", check=True)
    at_lock = tmp_path / "at_lock"
    with open(out / ".sweep.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        args = ["run", "sweeps/bandit.toml", "--variants", "lapsrl_gaussian", *common, "--no-checkpoints"]
        proc = subprocess.Popen(
            [sys.executable, "-c", AT_LOCK, str(at_lock), *map(str, args)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 300
        while not at_lock.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)  # polls for the child's signal; the order comes from the file, not the wait
        assert at_lock.exists(), "the run never reached the lock"
        assert (out / "lapsrl_gaussian" / "summary.json").exists()  # its results are written, then the lock
        assert proc.poll() is None, proc.communicate()
        assert list(json.loads((out / "sweep.json").read_text())["variants"]) == ["psrl"]
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert list(json.loads((out / "sweep.json").read_text())["variants"]) == ["psrl", "lapsrl_gaussian"]
