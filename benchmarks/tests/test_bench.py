"""benchmarks/tools/bench.py: the benchmark's rows, one per seed count plus the Python-loop baseline (the step
counts it reports are those an ordinary run of the same seeds and episodes records) and a group's row; bad
--seeds is a one-line error, exit 2."""

import pytest
from conftest import ROOT

from benchmarks.tools import bench
from lapsrl_mjx import experiments, runner, settings, sweeps


def test_bench_rows_and_ratios():
    sweep = sweeps.load(
        ROOT / "sweeps/bandit.toml", overrides=["episodes=4", "max_steps=50"], only=["lapsrl_gaussian"]
    )
    exp = experiments.get(sweep.experiment)
    cfg = sweep.variants["lapsrl_gaussian"]
    rows = bench.bench_chunk(
        exp, cfg, seeds_list=[1, 3], loop_seeds=2, chunk=2, repeats=2, start=1, loop_repeats=1
    )
    assert [(r["mode"], r["seeds"]) for r in rows] == [("vmap", 1), ("vmap", 3), ("python loop", 2)]
    assert all(r["chunk_s"] > 0 and r["seed_episodes_per_s"] > 0 for r in rows)
    # the timed chunk is episodes 2-3 (after start=1): an ordinary 3-episode run of the same seeds
    # records the Langevin steps of those episodes; the bench must report the most any seed took
    run = runner.run_variant(exp, cfg, seeds=3, base_seed=sweep.seed, episodes=3, chunk=3, ckpt_dir=None)
    per_seed = run.metrics["langevin_steps"][:, 1:3].sum(axis=1)
    assert rows[1]["max_steps"] == int(per_seed.max()) and rows[0]["max_steps"] == int(per_seed[0])
    assert 0 < rows[0]["max_steps"] <= 2 * 50  # max_steps=50 caps each episode
    # the loop runs its two seeds one after the other: their steps add up
    assert rows[2]["max_steps"] == int(per_seed[:2].sum())
    table = bench.format_table(rows, "h")
    assert "| Langevin steps | us / step |" in table and table.count("\n| vmap |") == 2


def test_bench_without_loop_baseline():
    # no loop baseline with loop_seeds=0: the vmapped rows alone
    sweep = sweeps.load(
        ROOT / "sweeps/bandit.toml", overrides=["episodes=3", "max_steps=30"], only=["lapsrl_gaussian"]
    )
    exp = experiments.get(sweep.experiment)
    rows = bench.bench_chunk(
        exp, sweep.variants["lapsrl_gaussian"], seeds_list=[2], loop_seeds=0, chunk=1, repeats=1, start=1
    )
    assert [r["mode"] for r in rows] == ["vmap"] and rows[0]["ratio_to_1_seed"] == 1.0


def test_bench_times_the_group_against_the_variant_alone():
    sweep = sweeps.load(
        ROOT / "sweeps/bandit.toml", ["episodes=4", "max_steps=300"], only=["lapsrl_gaussian"]
    )
    cfg = sweep.variants["lapsrl_gaussian"]
    group = [settings.update(cfg, alpha_per_n=a) for a in (0.25, 1.0, 4.0)]
    exp = experiments.get(sweep.experiment)
    rows = bench.bench_chunk(
        exp, group[0], seeds_list=[2], loop_seeds=1, chunk=1, repeats=1, start=1, group=group
    )
    alone, grouped = rows[0], rows[1]
    assert (
        alone["mode"] == "vmap" and grouped["mode"].startswith("group of 3 (") and grouped["group_size"] == 3
    )
    # 3 variants x 2 seeds ran in the group's chunk after one untimed episode (run as the group's own
    # program); every chain took Langevin steps; the group's first variant is the one alone, on the same
    # data, so the group's most steps are at least the alone's
    assert grouped["seed_episodes_per_s"] == pytest.approx(3 * 2 / grouped["chunk_s"])
    assert grouped["max_steps"] > 0 and alone["max_steps"] > 0
    assert grouped["max_steps"] >= alone["max_steps"]
    assert "group of 3" in bench.format_table(rows, "h")


@pytest.mark.parametrize("seeds", ["1,x", "0", ","])
def test_bench_seeds_bad(seeds, capsys):
    code = bench.main([str(ROOT / "sweeps/bandit.toml"), "--seeds", seeds])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "--seeds" in err, err
