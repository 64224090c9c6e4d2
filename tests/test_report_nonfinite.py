"""Non-finite posterior samples: counted in the summary table, never averaged into a curve."""

import dataclasses
import json

import numpy as np

from lapsrl_mjx import report, stats, store
from lapsrl_mjx.experiments import bandit
from lapsrl_mjx.settings import build


def test_mean_se_leaves_non_finite_values_out():
    v = np.array([[1.0, 2.0, np.nan], [3.0, np.inf, np.nan], [5.0, 4.0, np.nan]])
    mean, se = report.mean_se(v)
    np.testing.assert_allclose(mean[:2], [3.0, 3.0])
    np.testing.assert_allclose(
        se[:2], [np.std([1, 3, 5], ddof=1) / np.sqrt(3), np.std([2, 4], ddof=1) / np.sqrt(2)]
    )
    assert np.isnan(mean[2])  # no finite value: no point drawn, not a zero
    assert report.count_masked(v) == 4
    assert report.nonfinite_samples({"regret": v}) is None


def test_summary_se_counts_every_seed_and_needs_two():
    # the summary tables' s.e.: sample std over seeds / sqrt(seeds); NaN, not zero, from one seed;
    # a non-finite seed makes it non-finite (the table flags it), unlike mean_se, which leaves it out
    assert stats.summary_se(np.array([1.0, 3.0, 5.0])) == np.std([1, 3, 5], ddof=1) / np.sqrt(3)
    assert np.isnan(stats.summary_se(np.array([2.0])))
    assert not np.isfinite(stats.summary_se(np.array([1.0, np.nan, 5.0])))
    assert stats.mean_se(np.array([2.0]))[1] == 0.0


def _write(tmp_path, variants):
    out = tmp_path / "bandit"
    cfg = dataclasses.asdict(build(bandit.Config, episodes=4))
    device = {"device_count": 1, "device_kind": "cpu", "platform": "cpu"}
    for name, m in variants.items():
        store.write_variant(out / name, m, {"wall_time_s": 1.0, "device": device, "resumed_from": 0})
    sweep = {"name": "bandit", "experiment": "bandit", "episodes": 4, "variants": {k: cfg for k in variants}}
    store.write_json(out / "sweep.json", sweep)
    return out


def _metrics(seeds=3, flags=None, nan_at=None):
    regret = np.ones((seeds, 4))
    if nan_at is not None:
        regret[nan_at] = np.nan
    m = {"regret": regret, "grad_evals": np.ones((seeds, 4), np.int32), "capped": np.zeros((seeds, 4), bool)}
    if flags is not None:
        m["nonfinite"] = flags
    return m


def test_summary_counts_non_finite_samples_and_masked_points(tmp_path):
    flags = np.zeros((3, 4), bool)
    flags[0, 2:] = True  # seed 0 diverged at episode 2 and stayed so
    flags[2, 3] = True
    out = _write(
        tmp_path, {"a": _metrics(flags=flags, nan_at=(0, 2)), "b": _metrics(flags=np.zeros((3, 4), bool))}
    )
    report.make_report(out)
    md = (out / "summary.md").read_text()
    header = next(ln for ln in md.splitlines() if ln.startswith("| variant"))
    assert "| non-finite samples |" in header
    col = header.split(" | ").index("non-finite samples")
    rows = {
        ln.split(" | ")[0].strip("| "): ln.split(" | ")
        for ln in md.splitlines()
        if ln.startswith("| a ") or ln.startswith("| b ")
    }
    assert rows["a"][col] == "3" and rows["b"][col] == "0"
    # the NaN regret at (seed 0, episode 2) makes seed 0's cumulative regret NaN from episode 2 on: 2 values
    assert "a, panel 'Expected regret': 2 non-finite values" in md


def test_summary_without_the_metric(tmp_path):
    out = _write(tmp_path, {"a": _metrics()})
    report.make_report(out)
    md = (out / "summary.md").read_text()
    assert "non-finite" not in md
    out2 = _write(tmp_path / "mixed", {"a": _metrics(), "b": _metrics(flags=np.ones((3, 4), bool))})
    report.make_report(out2)
    md = (out2 / "summary.md").read_text()
    assert "| n/a |" in md and "| 12 |" in md
    json.loads((out2 / "sweep.json").read_text())
