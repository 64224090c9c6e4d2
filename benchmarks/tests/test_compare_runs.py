"""benchmarks.tools.compare_runs: shares of equal seed-episode entries, over a common prefix of episodes."""

import numpy as np

from benchmarks.tools import compare_runs


def _run(root, solved):
    (root / "v").mkdir(parents=True)
    np.savez(root / "v" / "metrics.npz", solved=np.asarray(solved))


def test_first_episodes_of_runs_of_different_lengths(tmp_path):
    # 2 seeds; run a has 2 episodes, run b 4 whose first 2 differ from a in one entry of 4
    _run(tmp_path / "a", [[1, 0], [0, 0]])
    _run(tmp_path / "b", [[1, 1, 1, 1], [0, 0, 1, 1]])
    assert compare_runs.compare(tmp_path / "a", tmp_path / "b") == {"v": {}}  # shapes differ: nothing
    assert compare_runs.compare(tmp_path / "a", tmp_path / "b", episodes=2) == {"v": {"solved": 0.75}}
    assert compare_runs.compare(tmp_path / "b", tmp_path / "b", episodes=3) == {"v": {"solved": 1.0}}
