import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# One XLA compilation cache for this test session (a fresh folder each session, shared with the CLI
# subprocesses): the runner compiles the same chunk program again for each run of a test (reference,
# interrupted, resumed), and the MJX programs dominate the suite's time on a CPU. Results do not change:
# a cached executable is the one XLA compiled for the same program.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="lapsrl_jax_cache_"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
# XLA:CPU's older fusion emitters compile this suite's many small programs faster: `XLA_FLAGS=... python3
# benchmarks/studies/program_cost.py --experiments bandit cartpole reacher --repeats 1` (CPU (Xeon), jax
# 0.10.2) printed compiles of 4.1 s against 6.9 s for the bandit's TINY chunk, 7.7 against 10.9 s for
# Cartpole's, 65.9 against 67.3 s for the MJX Reacher's. The tests check what the programs compute, which
# both emitters must get right; a user's own XLA_FLAGS replace this. Only where this XLA knows the flag:
# an unknown flag in XLA_FLAGS aborts the process (jax 0.11.2's XLA no longer has it). The probe runs once
# per session: the test processes xdist starts inherit its outcome through the environment.
_EMITTERS_FLAG = "--xla_cpu_use_fusion_emitters=false"


def _xla_accepts(flags: str) -> bool:
    """Whether a process with these XLA_FLAGS starts jax's CPU backend (an unknown flag aborts it)."""
    env = {**os.environ, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu"}
    probe = [sys.executable, "-c", "import jax; jax.devices()"]
    return subprocess.run(probe, env=env, capture_output=True, timeout=300).returncode == 0


if "XLA_FLAGS" not in os.environ and not os.environ.get("LAPSRL_TEST_XLA_PROBED"):
    os.environ["LAPSRL_TEST_XLA_PROBED"] = "1"
    if _xla_accepts(_EMITTERS_FLAG):
        os.environ["XLA_FLAGS"] = _EMITTERS_FLAG
# two test processes (pyproject.toml: pytest -n 2) on a GPU machine must not each take 75% of its memory
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")


def run_cli(*args, env=None, cwd=ROOT, check=False, timeout=600):
    """Run ``python -m lapsrl_mjx ARGS`` in a subprocess; returns the CompletedProcess."""
    full_env = {**os.environ, **(env or {})}
    proc = subprocess.run(
        [sys.executable, "-m", "lapsrl_mjx", *map(str, args)],
        cwd=cwd,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}")
    return proc


@pytest.fixture
def cli():
    return run_cli


# The files that take longest, longest first (worker time of the suite on the 2-core CPU, most of it
# compiling MJX programs). The two xdist workers take files in collection order (pyproject.toml:
# --no-loadscope-reorder, else xdist orders files by their number of tests): starting with the long ones
# leaves the short ones to even out the two workers' ends.
LONGEST_FIRST = (
    "test_contract.py",
    "test_reacher_baselines.py",
    "test_reacher_env.py",
    "test_sweeps_cli.py",
    "test_reproduce.py",
    "test_groups.py",
    "test_runner.py",
    "test_pallas_sarah.py",
    "test_slices.py",
    "test_sarah_ld.py",
)


# Files whose tests run the contract test's programs (the experiments' TINY settings) join its work unit,
# so that they run after it in the same worker, which then holds those programs (programs.compiled): run in
# the other worker at the same time, they would trace and compile the same MJX programs again.
WITH_THE_CONTRACT = ("test_reacher_experiment.py", "test_reacher_oracle.py")


def pytest_xdist_make_scheduler(config, log):
    if config.getoption("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling

    class SharedPrograms(LoadFileScheduling):
        def _split_scope(self, nodeid):
            path = super()._split_scope(nodeid)
            head, _, name = path.rpartition("/")
            return f"{head}/test_contract.py" if name in WITH_THE_CONTRACT else path

    return SharedPrograms(config, log)


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: in-file order kept
