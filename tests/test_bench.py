"""The benchmark's rows: one per seed count plus the Python-loop baseline; the step counts it reports
are those an ordinary run of the same seeds and episodes records."""

from conftest import ROOT

from lapsrl_mjx import bench, experiments, runner, sweeps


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
