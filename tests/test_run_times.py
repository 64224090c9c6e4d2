"""lapsrl_mjx/tools/run_times.py: chunk sums and aggregate rates of summary.json files, against hand-computed
values."""

import json

import pytest

from lapsrl_mjx.tools import run_times


def _summary(**kw):
    base = {
        "sweep": "s",
        "variant": "v",
        "seeds": 4,
        "episodes": 10,
        "episodes_done": 6,
        "chunk_times_s": [2.0, 3.0, 1.0],
        "compile_time_s": 5.0,
        "wall_time_s": 11.0,
        "summary": {},
    }
    return base | kw


def test_env_step_rate_over_the_chunks_only():
    r = run_times.run_times(_summary(summary={"env steps per seed": 300.0}))
    # 4 seeds x 300 steps over 2 + 3 + 1 = 6 s of chunks (compile left out): 200 env steps/s
    assert r["rate"] == pytest.approx(200.0) and r["unit"] == "env steps/s"
    assert r["chunks"] == 3 and r["chunk_s"] == (1.0, 3.0) and r["chunks_total_s"] == pytest.approx(6.0)


def test_seed_episode_rate_counts_the_episodes_done_not_asked():
    r = run_times.run_times(_summary())
    assert r["rate"] == pytest.approx(4 * 6 / 6.0) and r["unit"] == "seed-episodes/s"


def test_a_seed_slice_counts_its_own_seeds():
    r = run_times.run_times(_summary(seeds=50, seed_range=[0, 25]))
    assert r["seeds"] == 25 and r["rate"] == pytest.approx(25 * 6 / 6.0) and r["run"] == "s/v seeds 0:25"


def test_a_run_without_chunks_is_refused(tmp_path, capsys):
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(_summary(chunk_times_s=[])))
    with pytest.raises(SystemExit, match="no chunk times"):
        run_times.main([str(path)])
    path.write_text(json.dumps(_summary()))
    run_times.main([str(path)])
    assert (
        "| s/v | ? | 4 | 6 | 3 | 1.0-3.0 | 6.0 | 5.0 | 11.0 | 4 seed-episodes/s |" in capsys.readouterr().out
    )
