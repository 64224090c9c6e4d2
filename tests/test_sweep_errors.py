"""Malformed sweep files and command lines: one-line error naming file and key, exit 2, nothing written.

Run in-process through ``lapsrl_mjx.cli.main`` (validation happens before jax is imported by the CLI).
"""

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from lapsrl_mjx import cli

GOOD = (ROOT / "sweeps/bandit.toml").read_text()


def sub(old, new):
    def edit(text):
        assert old in text, old
        return text.replace(old, new, 1)

    return edit


def prepend(line):
    return lambda text: line + "\n" + text


def append(block):
    return lambda text: text + "\n" + block + "\n"


PSRL = '[variants.psrl]\nagent = "psrl"'
# (case id, edit of the file text or None, extra argv, key named in the error, words in the error)
CASES = [
    ("unknown top-level key", prepend("bogus = 1"), [], "bogus", "unknown top-level key"),
    ("seeds wrong type", sub("seeds = 50", 'seeds = "fifty"'), [], "seeds", "expected int"),
    ("seeds bool", sub("seeds = 50", "seeds = true"), [], "seeds", "expected int"),
    ("seeds zero", sub("seeds = 50", "seeds = 0"), [], "seeds", "must be in"),
    ("episodes negative", sub("episodes = 100", "episodes = -5"), [], "episodes", "must be in"),
    ("seed out of range", sub("seed = 0", "seed = -1"), [], "seed", "must be in"),
    ("chunk exceeds episodes", sub("chunk = 25", "chunk = 500"), [], "chunk", "exceeds"),
    (
        "config not a table",
        lambda t: "config = 3\n" + t.split("[config]")[0],
        [],
        "config",
        "expected a table",
    ),
    (
        "unknown key in config",
        sub("[config]", "[config]\npulls_per_epsiode = 3"),
        [],
        "pulls_per_epsiode",
        "unknown key",
    ),
    (
        "unknown key in variant",
        sub(PSRL, PSRL + "\nprior_sdt = 2.0"),
        [],
        "variants.psrl.prior_sdt",
        "unknown key",
    ),
    (
        "unknown nested table",
        append("[variants.psrl.extra]\nx = 1"),
        [],
        "variants.psrl.extra",
        "unknown key",
    ),
    (
        "int field float",
        sub("pulls_per_episode = 20", "pulls_per_episode = 2.5"),
        [],
        "pulls_per_episode",
        "expected int",
    ),
    ("float field string", sub("\nstd = 1.0\n", '\nstd = "wide"\n'), [], "prior.std", "expected float"),
    ("string field number", sub('kind = "mixture"', "kind = 2"), [], "prior.kind", "expected str"),
    (
        "old flat name",
        sub("[variants.psrl]", '[variants.psrl]\nprior_std = "wide"'),
        [],
        "variants.psrl.prior.std",
        "expected float",
    ),
    ("bad choice", sub('agent = "psrl"', 'agent = "ucb"'), [], "agent", "must be one of"),
    ("negative alpha", sub("alpha_per_n = 0.25", "alpha_per_n = -1.0"), [], "alpha_per_n", "must be in"),
    ("zero std", sub("reward_std = 0.5", "reward_std = 0.0"), [], "reward_std", "must be in"),
    ("episodes per variant", sub(PSRL, PSRL + "\nepisodes = 5"), [], "episodes", "top level"),
    (
        "variant not a table",
        lambda t: t.split("[variants.psrl]")[0] + "[variants]\npsrl = 3\n",
        [],
        "variants.psrl",
        "expected a table",
    ),
    (
        "empty variants table",
        lambda t: t.split("[variants.psrl]")[0] + "[variants]\n",
        [],
        "variants",
        "no variant",
    ),
    ("invalid combination", sub(PSRL, PSRL + '\nprior = "mixture"'), [], "variants.psrl", "conjugate prior"),
    (
        "unknown experiment",
        sub('experiment = "bandit"', 'experiment = "pong"'),
        [],
        "experiment",
        "unknown experiment",
    ),
    ("missing experiment", sub('experiment = "bandit"', ""), [], "experiment", "missing"),
    ("toml syntax", append("[variants.psrl"), [], "toml", ""),
    ("unknown --variants", None, ["--variants", "psrl,nosuch"], "variants", "nosuch"),
    ("--set unknown key", None, ["--set", "nosuch_field=1"], "nosuch_field", "unknown key"),
    (
        "--set unknown variant",
        None,
        ["--set", "variants.nosuch.prior_std=2"],
        "variants.nosuch.prior_std",
        "no variant",
    ),
    ("--set without =", None, ["--set", "max_steps"], "max_steps", "key=value"),
    ("--set out of range", None, ["--set", "max_steps=0"], "max_steps", "must be in"),
    ("--set wrong type", None, ["--set", "likelihood_std=wide"], "likelihood_std", "expected float"),
    ("--set chunk exceeds episodes", None, ["--set", "episodes=5", "--set", "chunk=6"], "chunk", "exceeds"),
    ("--seeds zero", None, ["--seeds", "0"], "seeds", "must be in"),
    ("--seeds negative", None, ["--seeds", "-4"], "seeds", "must be in"),
]


@pytest.fixture(autouse=True)
def no_run(monkeypatch):
    """A case that validation lets through fails at once instead of running the sweep."""
    from lapsrl_mjx import runner

    def refuse(*args, **kwargs):
        raise AssertionError("validation let a bad sweep through to the runner")

    monkeypatch.setattr(runner, "run_variant", refuse)


@pytest.mark.parametrize("edit,argv,key,words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_sweep_one_line_exit_2_nothing_written(tmp_path, capsys, edit, argv, key, words):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD if edit is None else edit(GOOD))
    out, ck = tmp_path / "res", tmp_path / "ck"
    code = cli.main(["run", str(path), "--out", str(out), "--checkpoints", str(ck), *argv])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert str(path) in err and key in err and words in err, err
    assert not out.exists() and not ck.exists()


def test_non_utf8_file(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes(GOOD.replace("# Experiment 1", "# Exp\xe9riment 1").encode("latin-1"))
    code = cli.main(["run", str(path), "--out", str(tmp_path / "r"), "--checkpoints", str(tmp_path / "c")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and str(path) in err and "UTF-8" in err, err
    assert not (tmp_path / "r").exists() and not (tmp_path / "c").exists()


def test_missing_file(tmp_path, capsys):
    code = cli.main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "nope.toml" in err and "no such file" in err, err


def test_a_directory_given_as_the_sweep_file(tmp_path, capsys):
    folder = tmp_path / "adir"
    folder.mkdir()
    code = cli.main(["run", str(folder), "--out", str(tmp_path / "r"), "--checkpoints", str(tmp_path / "c")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and str(folder) in err and "a directory" in err, err
    assert not (tmp_path / "r").exists() and not (tmp_path / "c").exists()


def test_mjx_import_prints_nothing():
    # mujoco.mjx probes its optional Warp backend and prints "Failed to import warp" where it is absent;
    # the package's MJX envs import it without that line (and without anything else on the console)
    code = "import lapsrl_mjx.envs.reacher, mujoco.mjx"
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "warp" not in proc.stdout + proc.stderr, proc.stdout + proc.stderr


def test_seeds_not_a_number(tmp_path, capsys):
    # validated with the sweep, like --set seeds=...: one line naming the file and the key, exit 2
    code = cli.main(["run", "sweeps/bandit.toml", "--seeds", "many", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "bandit.toml" in err and "seeds" in err, err
    assert "expected int" in err and not (tmp_path / "r").exists()


def test_list_names_every_sweep_and_the_plan(capsys):
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    for p in sorted(Path("sweeps").glob("*.toml")):
        assert str(p) in out
    plan = [line for line in out.splitlines() if "paper.toml" in line]
    assert len(plan) == 1 and plan[0].startswith("plan"), plan
    assert "sweeps/cartpole.toml  [cartpole, 6 variants]" in out


# run --time-limit 0 stops after the first chunk; a reproduction of 0 s would run nothing
@pytest.mark.parametrize(
    "command,limit",
    [("run", "-5"), ("run", "nan"), ("reproduce", "0"), ("reproduce", "-5"), ("reproduce", "nan")],
)
def test_time_limit_out_of_range(tmp_path, capsys, command, limit):
    target = ["sweeps/bandit.toml"] if command == "run" else ["--quick"]
    code = cli.main([command, *target, "--time-limit", limit, "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "--time-limit" in err, err
    assert not (tmp_path / "r").exists()
