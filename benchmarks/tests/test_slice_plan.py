"""benchmarks/tools/slice_plan.py: which seeds a folder lacks, and the slices that run them."""

import json

import numpy as np
import pytest

from benchmarks.tests.conftest import ROOT
from benchmarks.tools import slice_plan
from lapsrl_mjx import settings, store, sweeps

GROUP = [["a", "b", "c", "d"]]


def test_the_earliest_missing_seed_first_with_its_group():
    missing = {"a": list(range(5, 50)), **{v: list(range(6, 50)) for v in "bcd"}}
    got = slice_plan.plan(missing, GROUP, 25)
    assert got[:2] == [(["a"], 5, 30), (["b", "c", "d"], 6, 14)]
    # once "a" meets the others again (seed 30), the four run as one program of 6 seeds
    assert got[4:] == [(["a", "b", "c", "d"], 30, 36), (["a", "b", "c", "d"], 36, 42)] + [
        (["a", "b", "c", "d"], 42, 48),
        (["a", "b", "c", "d"], 48, 50),
    ]
    for v, seeds in missing.items():  # every missing seed once, no slice above 25 chains
        ran = [s for names, a, b in got if v in names for s in range(a, b)]
        assert ran == seeds
    assert all(len(names) * (b - a) <= 25 for names, a, b in got)


def test_holes_other_groups_and_fewer_chains_than_variants():
    # "a" misses 0-1 and 4, "b" 0-3: a slice stops where one of its variants has its seed
    got = slice_plan.plan({"a": [0, 1, 4], "b": [0, 1, 2, 3], "x": [2]}, [["a", "b"], ["x"]], 10)
    assert got == [(["a", "b"], 0, 2), (["b"], 2, 4), (["x"], 2, 3), (["a"], 4, 5)]
    # three variants, two chains: one seed of two of them, then the third
    assert slice_plan.plan({v: [0] for v in "abc"}, [["a", "b", "c"]], 2) == [
        (["a", "b"], 0, 1),
        (["c"], 0, 1),
    ]
    assert slice_plan.plan({"a": [], "b": []}, [["a", "b"]], 5) == []
    with pytest.raises(ValueError, match="at least 1"):
        slice_plan.plan({"a": [0]}, [["a"]], 0)


def test_a_variant_behind_its_group_joins_it_from_the_latest_seed_down():
    # "a" misses 41-49, the others 18-49: from seed 18 up, "a" meets them only at 41 and runs alone
    # (four slices); from 49 down the four run as one program first (three)
    missing = {"a": list(range(41, 50)), **{v: list(range(18, 50)) for v in "bcd"}}
    assert len(slice_plan.upward(missing, GROUP, 38)) == 4
    got = slice_plan.plan(missing, GROUP, 38)
    assert got == [(["a", "b", "c", "d"], 41, 50), (["b", "c", "d"], 29, 41), (["b", "c", "d"], 18, 29)]
    for v, seeds in missing.items():
        assert sorted(s for names, a, b in got if v in names for s in range(a, b)) == seeds
    # a tie (three slices either way) keeps the upward plan, earliest seeds first
    tie = {"a": [0, 1, 2], "b": [1, 2]}
    assert slice_plan.plan(tie, [["a", "b"]], 2) == [(["a"], 0, 2), (["b"], 1, 3), (["a"], 2, 3)]


def _rows(tmp_path):
    """Step times at 5, 10 and 50 chains (40, 50, 130 us: 2 us a chain from 10 to 50), device "card"."""
    rows = [{"chains": 5, "us_per_step": 40.0}, {"chains": 10, "us_per_step": 50.0}]
    f = tmp_path / "rows.json"
    f.write_text(json.dumps({"device": "card", "rows": rows + [{"chains": 50, "us_per_step": 130.0}]}))
    return f


def _finished(folder, cfg, sweep, a, b, done=None):
    summary = {
        "config": settings.to_dict(cfg),
        "experiment": sweep.experiment,
        "seeds": sweep.seeds,
        "episodes": sweep.episodes,
        "episodes_done": sweep.episodes if done is None else done,
        "seed": sweep.seed,
        "seed_range": [a, b],
    }
    store.write_variant(folder, {"return": np.zeros((b - a, sweep.episodes))}, summary)


def test_missing_seeds_reads_finished_slices_of_these_settings(tmp_path, capsys):
    path = ROOT / "sweeps" / "reacher.toml"
    sweep = sweeps.load(path)
    d = tmp_path / "reacher"
    cfg = sweep.variants["learns_sqrt_branch_4n"]
    _finished(d / "learns_sqrt_branch_4n.seeds_0_5", cfg, sweep, 0, 5)
    _finished(d / "learns_sqrt_branch_4n.seeds_10_12", cfg, sweep, 10, 12, done=3)  # unfinished: not counted
    other = settings.update(
        sweep.variants["paper_alpha_10000n"], fixed_steps=10
    )  # other settings: not counted
    _finished(d / "paper_alpha_10000n.seeds_0_6", other, sweep, 0, 6)
    for v in ("beyond_paper_fitted_std", "paper_alpha_100000n"):
        _finished(d / f"{v}.seeds_0_6", sweep.variants[v], sweep, 0, 6)
    missing = slice_plan.missing_seeds(d, sweep)
    assert missing["learns_sqrt_branch_4n"] == list(range(5, 50))
    assert missing["paper_alpha_10000n"] == list(range(50))
    assert missing["beyond_paper_fitted_std"] == missing["paper_alpha_100000n"] == list(range(6, 50))
    assert slice_plan.main([str(path), str(tmp_path), "--chains", "30"]) == 0
    out = capsys.readouterr().out
    assert "| learns_sqrt_branch_4n | 0-4 | 5-49 |" in out and "| paper_alpha_10000n | - | 0-49 |" in out
    # seed 0 first: paper_alpha_10000n alone; then from 5 and 6 as above
    lines = [line.split()[0] for line in out.splitlines() if line.startswith("  reacher/")]
    assert lines[:3] == [
        "reacher/paper_alpha_10000n:0:30",
        "reacher/learns_sqrt_branch_4n:5:35",
        "reacher/beyond_paper_fitted_std,paper_alpha_100000n:6:21",
    ]
    assert slice_plan.main([str(path), str(tmp_path), "--chains", "30", "--next"]) == 0
    assert capsys.readouterr().out == "reacher/paper_alpha_10000n:0:30\n"
    # a folder with the variant whole: nothing left of it
    _finished(d / "paper_alpha_10000n", sweep.variants["paper_alpha_10000n"], sweep, 0, 50)
    assert slice_plan.missing_seeds(d, sweep)["paper_alpha_10000n"] == []


def test_step_time_is_linear_in_the_chains_and_the_estimate_uses_the_sweep_s_steps(tmp_path, capsys):
    rows = [{"chains": 10, "us_per_step": 50.0}, {"chains": 5, "us_per_step": 40.0}]
    rows.append({"chains": 50, "us_per_step": 130.0})
    assert slice_plan.step_time(rows, 5) == pytest.approx(40.0)
    assert slice_plan.step_time(rows, 30) == pytest.approx(90.0)  # between 10 (50) and 50 (130): 2 us a chain
    assert slice_plan.step_time(rows, 1) == pytest.approx(32.0)  # below: the line through 5 and 10
    assert slice_plan.step_time(rows, 60) == pytest.approx(150.0)  # above: the line through 10 and 50
    with pytest.raises(ValueError, match="fewer than two"):
        slice_plan.step_time(rows[:1], 5)
    f = tmp_path / "rows.json"
    f.write_text(json.dumps({"device": "card", "rows": rows}))
    path = ROOT / "sweeps" / "reacher.toml"
    # an empty folder: the first slice is the four variants' seeds 0-6 (28 chains, 86 us a step):
    # 99 samplings x 150,000 steps x 86 us = 1,277.1 s
    assert slice_plan.main([str(path), str(tmp_path), "--chains", "30", "--rows", str(f)]) == 0
    first = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("  reacher/"))
    # its device time: 1.17 x 1,277.1 + 100 s
    assert first.endswith(
        ":0:7   (28 chains; sampler about 1,277 s at 86.0 us a step, GPU time about 1,594 s, card)"
    )
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"rows": rows[:1]}))  # one chain count: no line to read a time off
    with pytest.raises(SystemExit):
        slice_plan.main([str(path), str(tmp_path), "--rows", str(bad)])
    assert "fewer than two chain counts" in capsys.readouterr().err


def test_seconds_pick_the_most_chains_whose_slices_each_fit(tmp_path, capsys):
    f = _rows(tmp_path)
    path, out = str(ROOT / "sweeps" / "reacher.toml"), str(tmp_path)
    # 28 chains (seeds 0-6 of the four variants) take about 1,594 s; 24 (seeds 0-5, 78 us a step):
    # 99 x 150,000 x 78 us = 1,158.3 s of sampler, 1.17 x 1,158.3 + 100 = 1,455 s
    args = [path, out, "--chains", "30", "--rows", str(f)]
    assert slice_plan.main([*args, "--seconds", "1594", "--next"]) == 0
    assert capsys.readouterr().out.endswith(":0:6\n")
    assert slice_plan.main([*args, "--seconds", "1595", "--next"]) == 0
    assert capsys.readouterr().out.endswith(":0:7\n")
    assert slice_plan.main([*args, "--seconds", "1500"]) == 0
    listing = capsys.readouterr().out
    assert "of at most 27 chains (each within 1,500 s of GPU time)" in listing
    assert "(24 chains; sampler about 1,158 s at 78.0 us a step, GPU time about 1,455 s, card)" in listing
    # one chain (32 us, the line through 5 and 10 chains): 475.2 s of sampler, about 656 s of GPU time
    assert slice_plan.main([*args, "--seconds", "600", "--next"]) == 1
    captured = capsys.readouterr()
    assert (
        captured.out == ""
        and "no slice fits 600 s of GPU time: one chain's takes about 656 s" in captured.err
    )
    for bad in ([path, out, "--seconds", "1500"], [*args, "--seconds", "0"]):  # no rows; no time
        with pytest.raises(SystemExit):
            slice_plan.main(bad)
        assert "--seconds needs --rows and a positive number" in capsys.readouterr().err


def test_seconds_bound_every_slice_not_only_the_first(tmp_path, capsys):
    f = _rows(tmp_path)
    path = ROOT / "sweeps" / "reacher.toml"
    sweep = sweeps.load(path)
    d = tmp_path / "reacher"
    _finished(d / "learns_sqrt_branch_4n.seeds_0_41", sweep.variants["learns_sqrt_branch_4n"], sweep, 0, 41)
    others = [v for v in sweep.variants if v != "learns_sqrt_branch_4n"]
    for v in others:
        _finished(d / f"{v}.seeds_0_18", sweep.variants[v], sweep, 0, 18)
    # 36 chains: 102 us a step, 99 x 150,000 x 102 us = 1,514.7 s of sampler, about 1,872 s of device
    # time; 39 chains (108 us) about 1,976. At 50 chains the first slice (the four variants' seeds 41-49,
    # 36 chains) would fit 1,900 s, the next (seeds 25-40 of three, 48 chains) would not
    args = [str(path), str(tmp_path), "--chains", "50", "--rows", str(f), "--seconds", "1900"]
    assert slice_plan.main(args) == 0
    listing = capsys.readouterr().out
    assert "3 slice(s) of at most 38 chains (each within 1,900 s of GPU time)" in listing
    lines = [line.split()[0] for line in listing.splitlines() if line.startswith("  reacher/")]
    group = ",".join(others)
    assert lines == [
        f"reacher/learns_sqrt_branch_4n,{group}:41:50",
        f"reacher/{group}:29:41",
        f"reacher/{group}:18:29",
    ]
    assert "(36 chains; sampler about 1,515 s at 102.0 us a step, GPU time about 1,872 s, card)" in listing
    assert slice_plan.main([*args, "--next"]) == 0
    assert capsys.readouterr().out == f"reacher/learns_sqrt_branch_4n,{group}:41:50\n"


def test_state_slices_stopped_early_run_first_and_its_finished_ones_count(tmp_path, capsys):
    f = _rows(tmp_path)
    path = ROOT / "sweeps" / "reacher.toml"
    sweep = sweeps.load(path)
    learns, *others = sweep.variants
    fitted, a4, a5 = others
    rec, state = tmp_path / "record", tmp_path / "state"
    _finished(rec / "reacher" / learns, sweep.variants[learns], sweep, 0, 50)
    for v in others:
        _finished(rec / "reacher" / f"{v}.seeds_0_25", sweep.variants[v], sweep, 0, 25)
        _finished(state / "reacher" / f"{v}.seeds_25_29", sweep.variants[v], sweep, 25, 29, done=99)
    _finished(state / "reacher" / f"{fitted}.seeds_29_31", sweep.variants[fitted], sweep, 29, 31)  # finished
    _finished(state / "reacher" / f"{a4}.seeds_29_31", sweep.variants[a4], sweep, 29, 31, done=60)
    # other settings: neither finished nor resumed
    other = settings.update(sweep.variants[a5], fixed_steps=10)
    _finished(state / "reacher" / f"{a5}.seeds_29_31", other, sweep, 29, 31, done=60)
    groups = [[learns, *others]]
    ready, resume = slice_plan.in_progress(state / "reacher", sweep, groups)
    assert ready == {learns: [], fitted: [29, 30], a4: [], a5: []}
    assert resume == [(others, 25, 29, 99), ([a4], 29, 31, 60)]
    args = [str(path), str(rec), "--chains", "50", "--rows", str(f), "--state", str(state)]
    assert slice_plan.main(args) == 0
    out = capsys.readouterr().out
    assert f"| {fitted} | 0-24, 29-30 | 25-28, 31-49 |" in out and f"| {a5} | 0-24 | 25-49 |" in out
    assert f"  {fitted}: seeds 29-30" in out
    # 12 chains (54 us a step) at episode 99 of 100: one sampling, 150,000 x 54 us = 8.1 s, and 1.17 x 8.1
    # + 50 s on a started machine; 2 chains (34 us, the line through 5 and 10) at episode 60: 40 samplings,
    # 204 s, 1.17 x 204 + 50
    lines = [line for line in out.splitlines() if line.startswith("  reacher/")]
    group = ",".join(others)
    assert lines[0] == (
        f"  reacher/{group}:25:29   (12 chains, at episode 99 of 100; sampler about 8 s at 54.0 us a step, "
        "GPU time about 59 s on a machine already started, card)"
    )
    assert lines[1].startswith(f"  reacher/{a4}:29:31   (2 chains, at episode 60 of 100; sampler about 204 s")
    assert lines[1].endswith("GPU time about 289 s on a machine already started, card)")
    # the rest, not the seeds in the state: a5 misses 29-49, the other two 31-49 (as one program)
    assert [line.split()[0] for line in lines[2:]] == [f"reacher/{a5}:29:50", f"reacher/{fitted},{a4}:31:50"]
    assert slice_plan.main([*args, "--next"]) == 0
    assert capsys.readouterr().out == f"reacher/{group}:25:29\n"
    # with --seconds the first session resumes them first: 2,000 - 59.5 - 288.7 = 1,652 s for the rest
    assert slice_plan.main([*args, "--seconds", "2000"]) == 0
    out = capsys.readouterr().out
    assert "(each within 1,652 s of GPU time: 2,000 less the resumed slices)" in out
    planned = [
        line for line in out.splitlines() if line.startswith("  reacher/") and "at episode" not in line
    ]
    assert all(
        float(line.split("GPU time about ")[1].split(" s")[0].replace(",", "")) <= 1652 for line in planned
    )
    # 38 chains of the two others (106 us a step) would take 1,942 s: 28 (86 us), 1,594 s
    assert "3 slice(s) of at most 29 chains" in out and ":31:45   (28 chains;" in out
    # without the state the record lacks seeds 25-49 of the three; 2,000 s hold 39 chains (108 us), 1,976 s
    assert slice_plan.main([*args[:-2], "--seconds", "2000"]) == 0
    out = capsys.readouterr().out
    assert "2 slice(s) of at most 41 chains (each within 2,000 s of GPU time)" in out
    assert f"reacher/{group}:25:38   (39 chains;" in out
    # seeds 25-28 of `fitted` finished in the record (another run): its stopped slice is not resumed
    _finished(rec / "reacher" / f"{fitted}.seeds_25_29", sweep.variants[fitted], sweep, 25, 29)
    assert slice_plan.main(args) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith("  reacher/")]
    assert lines[0].startswith(f"  reacher/{a4},{a5}:25:29   (8 chains, at episode 99 of 100;")
    # the state's finished seeds 29-30 of `fitted` recorded: no longer listed as not yet in the record
    assert f"  {fitted}: seeds 29-30" in out
    _finished(rec / "reacher" / f"{fitted}.seeds_29_31", sweep.variants[fitted], sweep, 29, 31)
    assert slice_plan.main(args) == 0
    out = capsys.readouterr().out
    assert "not yet in" not in out and f"| {fitted} | 0-30 | 31-49 |" in out
    with pytest.raises(SystemExit):
        slice_plan.main([*args[:-1], str(tmp_path / "none")])
    assert "no such folder" in capsys.readouterr().err
