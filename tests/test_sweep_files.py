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


def test_the_plan_keeps_fig1_the_paper_s_and_puts_the_pendulum_beyond_it(tmp_path):
    entries = plan.load_plan(ROOT / plan.DEFAULT_PLAN)
    beyond = {e.name: (e.panel, e.role, e.label) for e in entries if e.panel not in plan.PAPER_PANELS}
    assert beyond == {
        "pendulum_oracle": ("pendulum", "oracle", ""),
        "pendulum": ("pendulum", "agents", "LaPSRL"),
        "pendulum_td3": ("pendulum", "agents", "TD3"),
    }
    bad = tmp_path / "paper.toml"
    bad.write_text('[[sweeps]]\nname = "p"\nfile = "p.toml"\npanel = "pendulum"\n')  # no role
    with pytest.raises(plan.PlanError, match="a pendulum sweep needs role 'oracle' or 'agents'"):
        plan.load_plan(bad)
