"""Variants that differ only in traced numbers run as one program (grouping.groups, runner.run_group)."""

import numpy as np
from conftest import ROOT, run_cli
from programs import assert_moved, assert_same_function

from lapsrl_mjx import grouping, runner, settings, sweeps
from lapsrl_mjx.experiments import bandit


def test_groups_of_the_paper_sweeps():
    cart = sweeps.load(ROOT / "sweeps/cartpole.toml")
    got = grouping.groups(cart.variants)  # lapsrl_n has its own max_steps (a static loop bound)
    assert ["lapsrl_100n", "lapsrl_1000n", "lapsrl_10000n"] in got and ["lapsrl_n"] in got, got
    assert ["lapsrl_bimodal"] in got and ["psrl"] in got and len(got) == 4, got
    reacher = sweeps.load(ROOT / "sweeps/reacher.toml")
    # eps is a number in two variants and Algorithm 2's word in the others: traced, the word as NaN
    order = ["learns_sqrt_branch_4n", "beyond_paper_fitted_std", "paper_alpha_10000n", "paper_alpha_100000n"]
    assert grouping.groups(reacher.variants) == [order]
    four = grouping.traced_numbers([reacher.variants[v] for v in order])
    assert sorted(four) == ["likelihood_std", "schedule.alpha_per_n", "schedule.eps"]
    assert four["schedule.alpha_per_n"].tolist() == [4.0, 156.25, 1e4, 1e5]
    np.testing.assert_allclose(four["likelihood_std"], [0.5, 0.08, 0.5, 0.5])
    np.testing.assert_array_equal(four["schedule.eps"], [1e6, 1e6, np.nan, np.nan])
    pair = grouping.traced_numbers([reacher.variants[v] for v in order[:2]])
    assert sorted(pair) == ["likelihood_std", "schedule.alpha_per_n"]  # the same eps: not traced
    assert reacher.group and not cart.group
    assert grouping.groups(sweeps.load(ROOT / "sweeps/bandit.toml").variants) == [
        ["psrl"],
        ["lapsrl_gaussian"],
        ["lapsrl_bimodal"],
    ]
    numbers = grouping.traced_numbers(
        [reacher.variants["paper_alpha_10000n"], reacher.variants["paper_alpha_100000n"]]
    )
    assert list(numbers) == ["schedule.alpha_per_n"] and numbers["schedule.alpha_per_n"].tolist() == [
        1e4,
        1e5,
    ]


BASE = sweeps.load(ROOT / "sweeps/bandit.toml", ["episodes=4", "max_steps=300"], only=["lapsrl_gaussian"])
CFG = BASE.variants["lapsrl_gaussian"]
KW = {"seeds": 3, "base_seed": 1, "episodes": 4, "chunk": 2}


def _alone(cfg, **kw):
    return runner.run_variant(bandit.EXPERIMENT, cfg, ckpt_dir=None, **KW, **kw).metrics


def _group(cfgs, ckpt=None, **kw):
    dirs = {n: None if ckpt is None else ckpt / n for n in cfgs}
    return runner.run_group(bandit.EXPERIMENT, cfgs, ckpt_dirs=dirs, **KW, **kw)


def test_a_group_equals_its_variants_run_alone():
    cfgs = {
        "a": settings.update(CFG, alpha_per_n=0.25),
        "b": settings.update(CFG, alpha_per_n=1.0),
        "c": settings.update(CFG, alpha_per_n=4.0),
    }
    assert grouping.groups(cfgs) == [["a", "b", "c"]]
    got = _group(cfgs)
    for name, cfg in cfgs.items():
        assert got[name].group == ("a", "b", "c")
        ref = _alone(cfg)
        assert ref.keys() == got[name].metrics.keys()
        for k in ref:  # another program: decisions exactly, floats to float32 rounding
            assert_same_function(got[name].metrics[k], ref[k], err_msg=f"{name} {k}")
    # each variant ran with its own alpha: another alpha moves the samples far beyond the tolerance
    assert_moved(got["c"].metrics["theta"], _alone(cfgs["a"])["theta"])
    assert_moved(got["c"].metrics["step_size"], got["a"].metrics["step_size"])


def test_a_word_and_a_number_of_one_setting_run_as_one_program():
    # Algorithm 2's tolerance 1/l against a fixed KL: NaN in the group's eps picks the formula per variant
    cfgs = {"word": settings.update(CFG, eps="algorithm2"), "number": settings.update(CFG, eps=1.0)}
    assert grouping.groups(cfgs) == [["word", "number"]]
    got = _group(cfgs)
    for name, cfg in cfgs.items():
        ref = _alone(cfg)
        for k in ref:
            assert_same_function(got[name].metrics[k], ref[k], err_msg=f"{name} {k}")
    # episode l > 1 has eps = 1/l < 1: a smaller step size than the fixed KL's (Algorithm 3's second branch)
    word, number = got["word"].metrics["step_size"], got["number"].metrics["step_size"]
    assert (word[:, 1:] < number[:, 1:]).all(), (word, number)
    assert_moved(word, number)


def test_a_nonfinite_chain_is_flagged_and_leaves_the_others_of_its_group_alone():
    # alpha = 1e-9 n makes Algorithm 3's step size explode: the chain turns non-finite
    cfgs = {
        "ok": settings.update(CFG, alpha_per_n=0.25),
        "bad": settings.update(CFG, alpha_per_n=1e-9),
    }
    got = _group(cfgs)
    assert got["bad"].metrics["nonfinite"].any() and not got["ok"].metrics["nonfinite"].any()
    assert np.isfinite(got["bad"].metrics["theta"]).all()  # the previous sample is kept
    ref = _alone(cfgs["ok"])
    for k in ref:
        assert_same_function(got["ok"].metrics[k], ref[k], err_msg=k)


def test_a_group_resumes_bit_identically_and_runs_only_its_unfinished_variants(tmp_path):
    cfgs = {"a": settings.update(CFG, alpha_per_n=0.25), "b": settings.update(CFG, alpha_per_n=1.0)}
    whole = _group(cfgs)
    _group(cfgs, tmp_path / "ck", stop_after_chunks=1)  # episodes 2 of 4 saved for both
    resumed = _group(cfgs, tmp_path / "ck", resume=True)
    for n in cfgs:
        assert resumed[n].resumed_from == 2 and resumed[n].group == ("a", "b")
        for k, v in whole[n].metrics.items():  # the same program: bit for bit
            np.testing.assert_array_equal(resumed[n].metrics[k], v, err_msg=f"{n} {k}")
    # a third variant joins: the finished two are read back, only the new one runs (alone)
    cfgs["c"] = settings.update(CFG, alpha_per_n=4.0)
    again = _group(cfgs, tmp_path / "ck", resume=True)
    assert again["a"].resumed_from == again["b"].resumed_from == 4 and again["c"].resumed_from == 0
    assert again["c"].group == () and again["a"].chunk_times_s == resumed["a"].chunk_times_s
    for k, v in whole["b"].metrics.items():
        np.testing.assert_array_equal(again["b"].metrics[k], v, err_msg=k)


def test_run_writes_each_variant_of_a_group_as_its_own(tmp_path):
    group = True  # a sweep without it runs as the other CLI tests check
    sweep = tmp_path / "g.toml"
    text = (ROOT / "sweeps/bandit.toml").read_text()
    text = text.replace("seed = 0\n", f"seed = 0\ngroup = {str(group).lower()}\n", 1)
    text = text.replace(
        '[variants.lapsrl_bimodal]\nagent = "lapsrl"\n',
        '[variants.lapsrl_big]\nagent = "lapsrl"\nschedule.alpha_per_n = 1.0\n\n[variants.lapsrl_bimodal]\n',
    )
    sweep.write_text(text)
    out, ck = tmp_path / "out", tmp_path / "ck"
    args = (
        "run",
        sweep,
        "--set",
        "episodes=4",
        "--set",
        "max_steps=300",
        "--seeds",
        "2",
        "--variants",
        "lapsrl_gaussian,lapsrl_big",
        "--out",
        out,
        "--checkpoints",
        ck,
        "--quiet",
    )
    run_cli(*args, check=True)
    import json

    for v in ("lapsrl_gaussian", "lapsrl_big"):
        s = json.loads((out / "g" / v / "summary.json").read_text())
        assert s["episodes_done"] == 4 and (s.get("group") == ["lapsrl_gaussian", "lapsrl_big"]) == group, s
    assert json.loads((out / "g" / "sweep.json").read_text()).get("group", False) == group


def test_slices_of_a_group_merge_with_their_group_and_count_once(tmp_path):
    import json

    from lapsrl_mjx import store
    from lapsrl_mjx.paper_report.data import Sweep
    from lapsrl_mjx.paper_report.extras import program_runs

    sweep = tmp_path / "g.toml"
    text = (ROOT / "sweeps/bandit.toml").read_text().replace("seed = 0\n", "seed = 0\ngroup = true\n", 1)
    text = text.replace(  # a variant that differs from lapsrl_gaussian in a traced number alone
        '[variants.lapsrl_bimodal]\nagent = "lapsrl"\n',
        '[variants.lapsrl_big]\nagent = "lapsrl"\nschedule.alpha_per_n = 1.0\n\n[variants.lapsrl_bimodal]\n',
    )
    sweep.write_text(text)
    out = tmp_path / "out"
    for rng in ("0:1", "1:2"):
        run_cli(
            "run",
            sweep,
            *("--set", "episodes=2", "--set", "max_steps=100", "--seeds", "2", "--seed-range", rng),
            *("--variants", "lapsrl_gaussian,lapsrl_big", "--out", out, "--no-checkpoints", "--quiet"),
            check=True,
        )
    pair = ["lapsrl_gaussian", "lapsrl_big"]
    summaries = {v: json.loads((out / "g" / v / "summary.json").read_text()) for v in pair}
    for s in summaries.values():  # merged from both slices, each slice's record names its program
        assert [(r["seed_range"], r.get("group")) for r in s["slices"]] == [([0, 1], pair), ([1, 2], pair)]
    # the two slices are two programs' runs, not four: each counted once with both variants
    sweep_json, metrics, summaries = store.read(out / "g")
    runs = program_runs(Sweep(None, out / "g", sweep_json, metrics, summaries))
    assert sorted(runs) == [(tuple(pair), (0, 1)), (tuple(pair), (1, 2))], runs
    first = summaries["lapsrl_gaussian"]["slices"][0]["chunk_time_s"]
    assert runs[(tuple(pair), (0, 1))] == first
