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


def test_episodes_take_the_chunks_of_those_episodes_only(capsys):
    one = _summary(chunk=1, chunk_times_s=[2.0, 3.0, 1.0, 4.0, 5.0, 6.0])
    r = run_times.run_times(one, (1, 4))
    # episodes 2-4: chunks 3 + 1 + 4 = 8 s for 4 seeds x 3 episodes
    assert r["chunks_total_s"] == pytest.approx(8.0) and r["iterations"] == 3 and r["chunks"] == 3
    assert r["rate"] == pytest.approx(4 * 3 / 8.0) and r["run"] == "s/v episodes 2-4"
    with pytest.raises(ValueError, match="not within the run's 6 episodes"):
        run_times.run_times(one, (4, 7))
    with pytest.raises(ValueError, match="chunks of one episode"):
        run_times.run_times(_summary(chunk=2), (0, 2))


def test_a_bad_episode_range_is_a_usage_error(tmp_path, capsys):
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(_summary(chunk=1, chunk_times_s=[1.0] * 6)))
    with pytest.raises(SystemExit) as e:
        run_times.main([str(path), "--episodes", "3"])
    assert e.value.code == 2 and "two whole numbers" in capsys.readouterr().err
    run_times.main([str(path), "--episodes", "0:2"])
    assert "| s/v episodes 1-2 | ? | 4 | 2 | 2 | 1.0-1.0 | 2.0 |" in capsys.readouterr().out


def test_the_device_is_each_call_s_card_where_calls_are_kept():
    def call(a, b, kind):
        return {"from": a, "to": b, "device": {"device_kind": kind}}

    ones = dict(chunk=1, chunk_times_s=[1.0] * 6, device={"device_kind": "H200"}, resumed_from=2)
    kept = _summary(**ones, calls=[call(0, 2, "H100"), call(2, 6, "H200")])
    assert run_times.run_times(kept)["device"] == "H100 / H200"
    assert run_times.run_times(kept, (0, 2))["device"] == "H100"
    assert run_times.run_times(kept, (1, 4))["device"] == "H100 / H200"
    # resumed, its earlier calls not kept: the last call's card, said so
    assert run_times.run_times(_summary(**ones), (0, 2))["device"] == "H200 (last call)"
    assert run_times.run_times(_summary(**ones | {"resumed_from": 0}))["device"] == "H200"
