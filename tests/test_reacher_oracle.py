"""The Reacher oracle (iCEM in the true MJX dynamics) beats a random policy by a wide margin.

Kept tiny for CPU (the experiment's TINY settings): 2 seeds, two episodes of 15 steps, iCEM with
horizon 10, 3 iterations, 16 sequences, 4 elites (about 800 env steps per plan instead of the paper
settings' 11,760). Compiling the MJX step twice (planner rollout and execution) dominates: 1-2 minutes
on a loaded 2-core CPU; the run itself takes about a second.
"""

from pathlib import Path

import numpy as np

from lapsrl_mjx import experiments, runner, sweeps
from lapsrl_mjx.experiments import reacher_oracle as ro
from lapsrl_mjx.settings import build

ROOT = Path(__file__).resolve().parents[1]


def test_sweep_file_loads_and_holds_the_paper_settings():
    sweep = sweeps.load(ROOT / "sweeps" / "reacher_oracle.toml")
    assert sweep.experiment == "reacher_oracle" and sweep.seeds == 50
    for cfg in sweep.variants.values():
        planner = cfg.planner.config()
        assert (planner.iterations, planner.population, planner.num_elites) == (8, 48, 5)
        assert cfg.episode_length == 50


def test_oracle_beats_random_policy_on_a_short_run():
    cfg = build(ro.Config, **ro.TINY)  # the contract's program: conftest.py runs this file after it
    p = cfg.planner
    assert (cfg.episodes, cfg.episode_length, p.horizon, p.iterations, p.population) == (2, 15, 10, 3, 16)
    assert experiments.get("reacher_oracle") is ro.EXPERIMENT
    res = runner.run_variant(ro.EXPERIMENT, cfg, seeds=2, base_seed=0, episodes=2, chunk=1, ckpt_dir=None)
    m = res.metrics
    print(
        "oracle",
        m["return"].ravel(),
        "random",
        m["random_return"].ravel(),
        f"run {res.chunk_times_s[0]:.1f} s",
    )
    assert m["return"].shape == (2, 2) and m["rewards"].shape == (2, 2, 15)
    assert m["init_qpos"].shape == (2, 2, 4) and m["init_qvel"].shape == (2, 2, 4)
    for v in m.values():
        assert np.all(np.isfinite(v))
    np.testing.assert_allclose(m["rewards"].sum(-1), m["return"], rtol=1e-5)
    # The initial states follow the reset distribution and differ between seeds.
    assert np.all(np.abs(m["init_qpos"][..., :2]) <= 0.1)
    assert np.all(np.linalg.norm(m["init_qpos"][..., 2:], axis=-1) < 0.2)
    assert not np.allclose(m["init_qpos"][0], m["init_qpos"][1])
    # Random actions cost 2/3 per step on average in control alone (about -10 over 15 steps, plus
    # the distance); the oracle stays near -0.2 to -0.3 per step.
    assert np.all(m["return"] > 0.5 * m["random_return"]), (m["return"], m["random_return"])
    assert np.all(m["return"] > m["random_return"] + 3.0)
    summary = ro.summary(m, cfg)
    assert summary["oracle return"] > summary["random return"]
    panels = ro.panels(m, cfg)
    assert panels[0].values.shape == (2, 2)
