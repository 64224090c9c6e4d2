"""Seed slices (``run --seed-range``): the slices of a variant are its seeds, merged into one result."""

import json
import shutil

import numpy as np
import pytest
from conftest import ROOT, run_cli

from lapsrl_mjx import slices

QUICK = ["--set", "episodes=4", "--set", "chunk=2", "--set", "max_steps=50", "--no-report", "--quiet"]


def test_parse_range_and_cover():
    assert slices.parse_range("0:25", 50) == (0, 25) and slices.parse_range(" 25 : 50 ", 50) == (25, 50)
    for bad in ("25", "3:3", "5:2", "0:51", "a:b", "-1:4"):
        with pytest.raises(slices.SliceError):
            slices.parse_range(bad, 50)
    assert slices.cover([(25, 50), (0, 25)], 50) == [(0, 25), (25, 50)]
    assert slices.cover([(0, 10), (0, 25), (10, 50)], 50) == [(0, 10), (10, 50)]
    assert slices.cover([(0, 25), (26, 50)], 50) is None and slices.cover([(0, 25)], 50) is None


def _run(tmp_path, out, *extra):
    return run_cli(
        "run",
        ROOT / "sweeps" / "bandit.toml",
        "--variants",
        "lapsrl_gaussian",
        "--seeds",
        "3",
        "--out",
        out,
        "--checkpoints",
        tmp_path / "ck",
        *QUICK,
        *extra,
    )


def test_slices_merge_into_the_run_of_all_seeds(tmp_path):
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    _run(tmp_path, whole, "--no-checkpoints").check_returncode()
    first = _run(tmp_path, parts, "--seed-range", "1:3")
    assert first.returncode == 0, first.stderr
    sweep = parts / "bandit"
    # one slice: its own folder and checkpoints, no variant result and no sweep.json yet
    assert (sweep / "lapsrl_gaussian.seeds_1_3" / "metrics.npz").exists()
    assert (tmp_path / "ck" / "bandit" / "lapsrl_gaussian.seeds_1_3").is_dir()
    assert not (sweep / "lapsrl_gaussian").exists() and not (sweep / "sweep.json").exists()
    part = json.loads((sweep / "lapsrl_gaussian.seeds_1_3" / "summary.json").read_text())
    assert part["seeds"] == 3 and part["seed_range"] == [1, 3]
    second = _run(tmp_path, parts, "--seed-range", "0:1")
    assert second.returncode == 0 and "merged into" in second.stderr, second.stderr
    merged = json.loads((sweep / "lapsrl_gaussian" / "summary.json").read_text())
    assert merged["seeds"] == 3 and [s["seed_range"] for s in merged["slices"]] == [[0, 1], [1, 3]]
    assert "seed_range" not in merged and "calls" not in merged  # a whole run's: those are its slices'
    assert len(merged["chunk_times_s"]) == 4  # two chunks per slice
    # each slice keeps its calls (episodes and machine), which the report reads
    assert [[(c["from"], c["to"]) for c in s["calls"]] for s in merged["slices"]] == [[(0, 4)], [(0, 4)]]
    assert list(json.loads((sweep / "sweep.json").read_text())["variants"]) == ["lapsrl_gaussian"]
    # the slices are the same seeds as the whole run: seed i's key does not depend on the slice
    a = np.load(whole / "bandit" / "lapsrl_gaussian" / "metrics.npz")
    b = np.load(sweep / "lapsrl_gaussian" / "metrics.npz")
    assert a.files == b.files
    for k in a.files:
        assert a[k].shape == b[k].shape and np.allclose(a[k], b[k], rtol=1e-5, atol=1e-6), k


def test_record_takes_finished_slices_and_merges_them(tmp_path):
    from lapsrl_mjx import record

    plan = tmp_path / "paper.toml"
    plan.write_text(
        f"""
[[sweeps]]
name = "bandit"
file = "{ROOT}/sweeps/bandit.toml"
panel = "bandit"
variants = ["lapsrl_gaussian"]
quick = ["seeds=3", "episodes=4", "chunk=2", "max_steps=50"]
"""
    )
    a, b, rec = tmp_path / "a", tmp_path / "b", tmp_path / "rec"
    _run(tmp_path, a, "--seed-range", "0:2").check_returncode()
    assert record.transfer(a, rec, quick=True, plan_path=plan) == ["bandit"]
    assert (rec / "bandit" / "lapsrl_gaussian.seeds_0_2").is_dir() and not (
        rec / "bandit" / "sweep.json"
    ).exists()
    status = lambda: json.loads((rec / "reproduce.json").read_text())["sweeps"]["bandit"]["status"]  # noqa: E731
    assert status() == "partial"
    _run(tmp_path, b, "--seed-range", "2:3").check_returncode()  # on another machine, without slice 0:2
    assert not (b / "bandit" / "lapsrl_gaussian").exists()
    assert record.transfer(b, rec, quick=True, plan_path=plan) == ["bandit"]
    summary = json.loads((rec / "bandit" / "lapsrl_gaussian" / "summary.json").read_text())
    assert summary["seeds"] == 3 and len(summary["slices"]) == 2 and status() == "done"
    assert list(json.loads((rec / "bandit" / "sweep.json").read_text())["variants"]) == ["lapsrl_gaussian"]
    assert record.transfer(b, rec, quick=True, plan_path=plan) == []
    shutil.rmtree(rec / "bandit" / "lapsrl_gaussian")  # its slices stay: merging them alone is a transfer
    assert record.transfer(b, rec, quick=True, plan_path=plan) == ["bandit"]
    assert json.loads((rec / "bandit" / "lapsrl_gaussian" / "summary.json").read_text())["seeds"] == 3


def test_bad_seed_range_is_one_line(tmp_path):
    proc = _run(tmp_path, tmp_path / "o", "--seed-range", "2:9")
    assert proc.returncode == 2 and "not within the sweep's 3 seeds" in proc.stderr, proc.stderr
    assert proc.stderr.strip().count("\n") == 0


def _machine_rows(lines: list[str]) -> list[list[str]]:
    """The cells of the rows of ``machines_section``'s table, without the header."""
    table = [line for line in lines if line.startswith("|")]
    assert table[0].startswith("| sweep / variant | seeds | episodes | machine |"), table
    return [[c.strip() for c in line.strip("|").split("|")] for line in table[2:]]


def test_the_report_names_each_slice_s_machine_where_they_differ():
    from types import SimpleNamespace

    from lapsrl_mjx.paper_report import machines_section

    def dev(kind):
        return {"device_count": 1, "device_kind": kind, "platform": "gpu", "host": "vm"}

    def sweep(*kinds, envs=None):
        slices_ = [{"seed_range": [25 * i, 25 * i + 25], "device": dev(k)} for i, k in enumerate(kinds)]
        for sl, env in zip(slices_, envs or [], strict=False):
            if env:
                sl["environment"] = {"mjx_jacobian": env}
        summ = {"device": dev(kinds[-1]), "versions": {"jax": "0.11.2"}, "slices": slices_}
        summ |= {"seeds": 25 * len(kinds), "episodes_done": 100}
        if envs and envs[-1]:
            summ["environment"] = {"mjx_jacobian": envs[-1]}
        return SimpleNamespace(entry=SimpleNamespace(name="oracle"), summaries={"icem": summ}, partial={})

    def rows(*kinds, envs=None):
        return _machine_rows(machines_section([sweep(*kinds, envs=envs)]))

    h100, h200 = ["1 x H100", "gpu", "vm"], ["1 x H200", "gpu", "vm"]
    # the machines are a table: a row a seed slice where they ran on different machines, else one row
    assert rows("H200", "H100") == [
        ["oracle", "0-24", "1-100", *h200, "-", "-"],
        ["oracle", "25-49", "1-100", *h100, "-", "-"],
    ]
    assert rows("H100", "H100") == [["oracle", "0-49", "1-100", *h100, "-", "-"]]
    # one card, two layouts (a slice from before summaries recorded it, one after): each slice's own
    assert rows("H100", "H100", envs=[None, "sparse"]) == [
        ["oracle", "0-24", "1-100", *h100, "-", "-"],
        ["oracle", "25-49", "1-100", *h100, "-", "mjx_jacobian = sparse"],
    ]
    same = rows("H100", "H100", envs=["sparse", "sparse"])
    assert same == [["oracle", "0-49", "1-100", *h100, "-", "mjx_jacobian = sparse"]]


def test_the_report_names_each_call_s_machine_where_the_calls_of_a_run_differ():
    from types import SimpleNamespace

    from lapsrl_mjx.paper_report import machines_section

    def dev(kind, flags=None):
        return {"device_count": 1, "device_kind": kind, "platform": "gpu", "host": "vm", "xla_flags": flags}

    def calls(*spans):  # (from, to, kind) of each call
        return [{"from": a, "to": b, "device": dev(k), "wall_time_s": 1.0} for a, b, k in spans]

    def section(summ):
        return machines_section(
            [SimpleNamespace(entry=SimpleNamespace(name="r"), summaries={"v": summ}, partial={})]
        )

    def rows(summ):
        return [r[1:] for r in _machine_rows(section(summ))]

    h100, h200 = ["1 x H100", "gpu", "vm", "-", "-"], ["1 x H200", "gpu", "vm", "-", "-"]
    mixed = calls((0, 20, "H100"), (20, 81, "H200"), (81, 100, "H200"))
    whole = {"device": dev("H200"), "versions": {}, "calls": mixed}
    # a row a span of calls on one machine, with its episodes
    assert rows(whole) == [["all", "1-20", *h100], ["all", "21-100", *h200]]
    # one machine throughout, or a history that starts after episode 0 (an older checkpoint): the last call's
    assert rows({**whole, "calls": calls((0, 20, "H200"), (20, 100, "H200"))}) == [["all", "all", *h200]]
    assert rows({**whole, "calls": calls((20, 81, "H100"), (81, 100, "H200"))}) == [["all", "all", *h200]]
    # seed slices: each slice's own calls
    sl = [
        {"seed_range": [0, 25], "device": dev("H200"), "calls": mixed},
        {"seed_range": [25, 50], "device": dev("H100"), "calls": calls((0, 100, "H100"))},
    ]
    merged = {"device": dev("H100"), "versions": {}, "slices": sl, "seeds": 50, "episodes_done": 100}
    assert rows(merged) == [["0-24", "1-20", *h100], ["0-24", "21-100", *h200], ["25-49", "1-100", *h100]]
    both = {**merged, "slices": [sl[0], {**sl[0], "seed_range": [25, 50]}]}
    assert rows(both) == [["0-49", "1-20", *h100], ["0-49", "21-100", *h200]]
    # XLA flags in a column of their own, a "|" in them escaped so that the table keeps its columns
    assert section({"device": dev("H200", "--a=1|2"), "versions": {}})[2] == (
        "| r | all | all | 1 x H200 | gpu | vm | --a=1\\|2 | - |"
    )
