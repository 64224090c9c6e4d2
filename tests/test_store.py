"""The results folder (store.py): what finished means, the sweep.json listing, and the atomic write."""

import json

import numpy as np
import pytest
from conftest import ROOT

from lapsrl_mjx import settings, store, sweeps

SWEEP = sweeps.load(ROOT / "sweeps" / "bandit.toml", ["seeds=3", "episodes=4"])


def _result(folder, name, **changes):
    record = {"sweep": "bandit", "variant": name, **store.RunIdentity.of(SWEEP)._asdict()}
    record |= {"config": settings.to_dict(SWEEP.variants[name]), "episodes_done": 4, "wall_time_s": 1.0}
    store.write_variant(folder, {"regret": np.zeros((3, 4))}, record | changes)


def test_a_result_is_finished_only_for_its_identity_config_and_every_episode(tmp_path):
    cfg = SWEEP.variants["psrl"]
    for name, changes in [
        ("seed", {"seed": 1}),
        ("exp", {"experiment": "cartpole"}),
        ("part", {"episodes_done": 3}),
    ]:
        _result(tmp_path / name, "psrl", **changes)
        assert not store.finished(tmp_path / name, cfg, SWEEP), name
    _result(tmp_path / "other", "lapsrl_gaussian")  # another variant's config
    assert not store.finished(tmp_path / "other", cfg, SWEEP)
    assert store.episodes_of(tmp_path / "part", cfg, SWEEP) == 3
    _result(tmp_path / "psrl", "psrl")
    assert store.finished(tmp_path / "psrl", cfg, SWEEP) and store.ran_all(
        store.read_summary(tmp_path / "psrl")
    )
    assert store.unfinished(tmp_path, SWEEP) == ["lapsrl_gaussian", "lapsrl_bimodal"]


def test_add_finished_lists_finished_variants_and_sweep_complete_needs_them_all(tmp_path):
    _result(tmp_path / "psrl", "psrl")
    _result(tmp_path / "lapsrl_gaussian", "lapsrl_gaussian", episodes_done=2)
    store.add_finished(tmp_path, SWEEP)
    listed = json.loads((tmp_path / store.SWEEP_FILE).read_text())
    assert list(listed["variants"]) == ["psrl"] and listed["wall_time_s"] == 1.0
    assert not store.sweep_complete(tmp_path, SWEEP)
    for name in ("lapsrl_bimodal", "lapsrl_gaussian"):
        _result(tmp_path / name, name)
    store.add_finished(tmp_path, SWEEP)
    assert list(json.loads((tmp_path / store.SWEEP_FILE).read_text())["variants"]) == list(SWEEP.declared)
    assert store.sweep_complete(tmp_path, SWEEP)
    other = sweeps.load(ROOT / "sweeps" / "bandit.toml", ["seeds=5", "episodes=4"])
    assert not store.sweep_complete(tmp_path, other)


def test_a_write_cut_off_leaves_the_old_file_whole_and_no_temporary_one(tmp_path):
    _result(tmp_path, "psrl")
    before = {f: (tmp_path / f).read_bytes() for f in store.FILES}

    class Unwritable:  # a metric that fails half-way through the write
        def __array__(self, *args, **kwargs):
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        store.write_variant(tmp_path, {"regret": np.ones(3), "bad": Unwritable()}, {"episodes_done": 0})
    assert {f: (tmp_path / f).read_bytes() for f in store.FILES} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(store.FILES)
