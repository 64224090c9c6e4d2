"""The benchmark's rows: one per seed count plus the Python-loop baseline, ratios to one seed."""

from conftest import ROOT

from lapsrl_mjx import bench, experiments, sweeps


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
    assert rows[0]["ratio_to_1_seed"] == 1.0
    for r in rows:
        assert r["chunk_s"] > 0 and r["seed_episodes_per_s"] == r["seeds"] * 2 / r["chunk_s"]
        assert r["ratio_to_1_seed"] == r["chunk_s"] / rows[0]["chunk_s"]
    # Langevin steps: at most max_steps per episode; every bandit seed has the same n, so the same
    # schedule, and the loop of two seeds runs twice one seed's steps
    one_seed, loop = rows[0]["max_steps"], rows[2]["max_steps"]
    assert 0 < one_seed <= 2 * 50 and rows[1]["max_steps"] == one_seed and loop == 2 * one_seed
    for r in rows:
        assert r["us_per_step"] == 1e6 * r["chunk_s"] / r["max_steps"]
    assert "| Langevin steps | us / step |" in bench.format_table(rows, "h")
