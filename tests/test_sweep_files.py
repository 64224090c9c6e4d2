"""Every sweep file loads as written, and with the overrides the reproduction's plan gives it."""

from pathlib import Path

import pytest

from lapsrl_mjx import plan, sweeps

ROOT = Path(__file__).resolve().parents[1]
FILES = [p for p in sorted((ROOT / "sweeps").glob("*.toml")) if p != ROOT / plan.DEFAULT_PLAN]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_sweep_file_loads_as_written(path):
    sweep = sweeps.load(path)
    assert sweep.variants and sweep.seeds >= 1 and 1 <= sweep.chunk <= sweep.episodes


@pytest.mark.parametrize("mode", ["full", "quick"])
def test_every_plan_entry_loads_with_its_overrides(mode):
    entries = plan.load_plan(ROOT / plan.DEFAULT_PLAN)
    assert {e.file.name for e in entries} <= {p.name for p in FILES}
    for entry in entries:
        sets = list(entry.full if mode == "full" else entry.quick)
        sweep = sweeps.load(ROOT / "sweeps" / entry.file.name, sets, list(entry.variants) or None)
        assert 1 <= sweep.chunk <= sweep.episodes, (entry.name, sweep.chunk, sweep.episodes)
