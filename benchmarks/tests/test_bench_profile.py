"""benchmarks/tools/bench_profile.py: ``benchmarks/tools/bench.py`` with one more chunk of each vmapped
program under the profiler, per Langevin step; the Python loop is not profiled."""

import json

from conftest import ROOT

from benchmarks.tools import bench_profile


def test_bench_profiles_each_vmapped_program(tmp_path, capsys):
    out = tmp_path / "bench.json"
    argv = [str(ROOT / "sweeps/bandit.toml"), "--variant", "lapsrl_gaussian", "--seeds", "2"]
    argv += ["--loop-seeds", "1", "--chunk", "1", "--start", "1", "--repeats", "1", "--loop-repeats", "1"]
    argv += ["--set", "episodes=3", "--set", "max_steps=30", "--profile", "2", "--out", str(out)]
    assert bench_profile.main(argv) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [("profile" in r) for r in rows] == [True, False]
    prof = rows[0]["profile"]
    assert prof["source"] == "host" and 1 <= len(prof["top"]) <= 2
    assert prof["kernels_per_step"] > 0 and prof["busy_us_per_step"] > 0
    printed = capsys.readouterr().out
    assert "vmap, 2 seeds, per Langevin step:" in printed and printed.count("| kernel | launches") == 1
