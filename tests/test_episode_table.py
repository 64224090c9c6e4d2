"""lapsrl_mjx/tools/episode_table.py: per-episode and block means over seeds against hand-computed values."""

import numpy as np
import pytest

from lapsrl_mjx.tools import episode_table

# 3 seeds x 4 episodes
RET = np.array([[-10.0, -8.0, -6.0, -4.0], [-12.0, -9.0, -7.0, -5.0], [-11.0, -7.0, -5.0, -3.0]])


def test_per_episode_mean_se_and_regret():
    rows = dict(episode_table.episode_table({"return": RET}, ["return"], [1, 4], oracle_mean=-3.0))
    (m1, s1), (m4, s4) = rows["return"]
    assert m1 == pytest.approx(-11.0) and s1 == pytest.approx(1.0 / np.sqrt(3))
    assert m4 == pytest.approx(-4.0)
    assert rows["regret vs oracle mean"][0][0] == pytest.approx(8.0)
    assert rows["regret vs oracle mean"][1][0] == pytest.approx(1.0)


def test_block_means_each_seed_first():
    rows = dict(episode_table.episode_table({"return": RET}, ["return"], [2, 4], block=2))
    (m12, s12), (m34, _) = rows["return"]
    # seed means over episodes 1-2: -9, -10.5, -9 -> mean -9.5, s.e. std([-9, -10.5, -9]) / sqrt(3)
    assert m12 == pytest.approx(-9.5)
    assert s12 == pytest.approx(np.std([-9.0, -10.5, -9.0], ddof=1) / np.sqrt(3))
    assert m34 == pytest.approx(-5.0)


def test_cli_refuses_episodes_beyond_the_run(tmp_path, capsys):
    path = tmp_path / "metrics.npz"
    np.savez(path, **{"return": RET})
    with pytest.raises(SystemExit, match="outside 1-4"):
        episode_table.main([str(path), "--episodes", "5"])
    episode_table.main([str(path), "--episodes", "1", "4", "--oracle-mean", "-3"])
    out = capsys.readouterr().out
    assert "3 seeds, 4 episodes" in out and "| regret vs oracle mean | 8 (" in out


def test_iteration_layout_reads_as_the_episodes_that_ended(tmp_path, capsys):
    # 2 seeds x 2 iterations x 3 slots (a PPO-like file): seed 0 ends episodes -10, -8 | -6;
    # seed 1 ends -12 | -9, -7 and a fourth (-5) that seed 0 lacks, so both are cut to 3 episodes
    ret = np.array([[[-10.0, -8.0, 0.0], [-6.0, 0.0, 0.0]], [[-12.0, 0.0, 0.0], [-9.0, -7.0, -5.0]]])
    done = np.array([[[1, 1, 0], [1, 0, 0]], [[1, 0, 0], [1, 1, 1]]], bool)
    per = episode_table.by_episode({"episode_return": ret, "episode_done": done})
    np.testing.assert_array_equal(per["return"], [[-10.0, -8.0, -6.0], [-12.0, -9.0, -7.0]])
    path = tmp_path / "metrics.npz"
    np.savez(path, episode_return=ret, episode_done=done)
    episode_table.main([str(path), "--episodes", "3", "--oracle-mean", "-3"])
    out = capsys.readouterr().out
    assert "2 seeds, 3 episodes" in out and "| return | -6.5 (" in out
    assert "| regret vs oracle mean | 3.5 (" in out


def test_same_state_regret_against_an_oracle_run(tmp_path, capsys):
    # the oracle's return on each seed-episode's state minus the agent's: 3 seeds x 4 episodes
    oracle = RET + np.array([[2.0], [4.0], [6.0]])  # seed s beaten by 2, 4, 6 in every episode
    rows = dict(episode_table.episode_table({"return": RET}, ["return"], [1, 4], oracle_run=oracle))
    (m1, s1), (m4, _) = rows["regret vs oracle, same state"]
    assert m1 == pytest.approx(4.0) and m4 == pytest.approx(4.0) and s1 == pytest.approx(2.0 / np.sqrt(3))
    with pytest.raises(SystemExit, match="the oracle run has 3 seeds x 2 episodes"):
        episode_table.episode_table({"return": RET}, ["return"], [4], oracle_run=oracle[:, :2])
    a, o = tmp_path / "agent.npz", tmp_path / "oracle.npz"
    np.savez(a, **{"return": RET})
    np.savez(o, **{"return": oracle, "random_return": oracle})
    episode_table.main([str(a), "--episodes", "2", "--oracle-run", str(o)])
    assert "| regret vs oracle, same state | 4 (" in capsys.readouterr().out


def test_paired_difference_takes_the_spread_out_of_the_seeds(tmp_path, capsys):
    # a run 2 better on every seed: the paired difference is 2 (0), though each run alone has the
    # seeds' spread; then a per-seed offset 1, 2, 3 with the first SEEDS = 2 seeds kept: 1.5 (0.5)
    a, b, c = tmp_path / "a.npz", tmp_path / "b.npz", tmp_path / "c.npz"
    np.savez(c, **{"return": RET + 2.0})
    np.savez(b, **{"return": RET})
    episode_table.main([str(c), "--minus", str(b), "--episodes", "4", "--block", "4"])
    out = capsys.readouterr().out
    assert "c.npz minus" in out and "| return | 2 (0) |" in out
    np.savez(a, **{"return": RET + np.array([[1.0], [2.0], [3.0]])})
    episode_table.main([str(a), "--minus", str(b), "--seeds", "2", "--episodes", "4"])
    assert "2 seeds" in (out := capsys.readouterr().out) and "| return | 1.5 (0.5) |" in out
    with pytest.raises(SystemExit, match="no oracle"):
        episode_table.main([str(a), "--minus", str(b), "--oracle-mean", "-3"])
    with pytest.raises(SystemExit, match="holds 3 seeds"):
        episode_table.main([str(a), "--seeds", "4"])
    np.savez(b, **{"return": RET[:2]})
    with pytest.raises(SystemExit, match="b.npz holds seeds 0-1; the table's are 0-2"):
        episode_table.main([str(a), "--minus", str(b)])


def test_seed_slices_read_as_one_run_against_the_oracles_same_seeds(tmp_path, capsys):
    # seeds 0-1 and 2-4 of a variant as two slices; the oracle holds seeds 0-5, seed s beaten by s
    ret = np.arange(20.0).reshape(5, 4) - 30.0
    oracle = np.concatenate([ret, ret[:1] - 99.0]) + np.arange(6.0)[:, None]
    for a, b in ((0, 2), (2, 5)):
        (tmp_path / f"v.seeds_{a}_{b}").mkdir()
        np.savez(tmp_path / f"v.seeds_{a}_{b}" / "metrics.npz", **{"return": ret[a:b]})
    np.savez(tmp_path / "oracle.npz", **{"return": oracle})
    first, second = (str(tmp_path / f"v.seeds_{r}" / "metrics.npz") for r in ("0_2", "2_5"))
    episode_table.main([first, second, "--episodes", "4", "--oracle-run", str(tmp_path / "oracle.npz")])
    out = capsys.readouterr().out
    assert "5 seeds, 4 episodes" in out and f"| return | {ret[:, 3].mean():.4g} (" in out
    assert "| regret vs oracle, same state | 2 (" in out  # mean of 0..4
    # the second slice alone is seeds 2-4: paired with the oracle's seeds 2-4, regret 3
    episode_table.main([second, "--episodes", "4", "--oracle-run", str(tmp_path / "oracle.npz")])
    out = capsys.readouterr().out
    assert "3 seeds (2-4)" in out and "| regret vs oracle, same state | 3 (" in out
    with pytest.raises(SystemExit, match="starts at seed 0; the slice before it stops at 4"):
        episode_table.main([second, first])
    # seeds 0-1 and 4 (a gap where seeds 2-3 are still to run): each row with the oracle's same seed
    (tmp_path / "v.seeds_4_5").mkdir()
    np.savez(tmp_path / "v.seeds_4_5" / "metrics.npz", **{"return": ret[4:5]})
    gap = [first, str(tmp_path / "v.seeds_4_5" / "metrics.npz"), "--episodes", "4"]
    episode_table.main([*gap, "--oracle-run", str(tmp_path / "oracle.npz")])
    out = capsys.readouterr().out
    assert "3 seeds (0-1, 4)" in out and "| regret vs oracle, same state | 1.667 (" in out  # mean of 0, 1, 4
    with pytest.raises(SystemExit, match="holds seeds 2-4; the table's are 0-1, 4"):
        episode_table.main([*gap, "--minus", second])
    with pytest.raises(SystemExit, match="holds seeds 2-4; the table's are 0-1"):
        episode_table.main([first, "--minus", second])
    with pytest.raises(SystemExit, match="several files must be seed slices"):
        episode_table.main([first, str(tmp_path / "oracle.npz")])
