"""The experiment contract, for every registered experiment (later ones join automatically).

Each experiment module defines ``TINY``, a dict of ``Config`` overrides (``episodes`` included) that
runs in seconds on a CPU. For each: init and one chunk jit-compile under a vmap over 2 seeds, every
metric is finite with shape ``[seeds, episodes, ...]``, and a run checkpointed after its first chunk
and resumed through orbax equals an uninterrupted run bit for bit (the carry of every experiment
round-trips: the Cartpole buffers, the MJX Reacher state).
"""

from types import SimpleNamespace

import numpy as np
import pytest

from lapsrl_mjx import experiments, runner, settings, sweep_run


def _tiny(name):
    exp = experiments.get(name)
    tiny = experiments.tiny(name)
    if not isinstance(tiny, dict) or "episodes" not in tiny:
        pytest.fail(
            f"experiment {name!r}: {exp.init.__module__} needs a module-level TINY dict of Config overrides "
            "(episodes included, at least 2) that runs in seconds on a CPU, for this contract test"
        )
    return exp, settings.build(exp.config, tiny)


@pytest.mark.parametrize("name", experiments.names())
def test_contract(name, tmp_path):
    exp, cfg = _tiny(name)
    episodes = cfg.episodes
    assert episodes >= 2, "TINY needs 2 episodes or more: one chunk before the checkpoint, one after"

    def run(**kw):
        return runner.run_variant(exp, cfg, seeds=2, base_seed=5, episodes=episodes, chunk=1, **kw)

    ref = run(ckpt_dir=None).metrics
    assert ref, "no metrics"
    for k, v in ref.items():
        assert v.shape[:2] == (2, episodes), (k, v.shape)
        if v.dtype.kind in "fc":
            assert np.isfinite(v).all(), f"{name}: metric {k} is not finite"
    assert exp.summary(ref, cfg) and exp.panels(ref, cfg)
    # summary.json records how an MJX Reacher was built (its mass-matrix layout), nothing for the others
    sweep = SimpleNamespace(
        name=name,
        experiment=name,
        variants={"v": cfg},
        seeds=2,
        episodes=episodes,
        chunk=1,
        seed=5,
        seed_range=None,
    )
    res = SimpleNamespace(
        metrics=ref, group=(), resumed_from=0, wall_time_s=0.0, compile_time_s=0.0, chunk_times_s=[], calls=[]
    )
    # what the experiment says of how its environment was built (the MJX Reacher's mass-matrix layout)
    want = (exp.environment(cfg) or None) if exp.environment is not None else None
    assert sweep_run.variant_record(sweep, "v", res).get("environment") == want, name
    part = run(ckpt_dir=tmp_path / "ck", stop_after_chunks=1)
    assert part.metrics[next(iter(ref))].shape[1] == 1
    resumed = run(ckpt_dir=tmp_path / "ck", resume=True)
    assert resumed.resumed_from == 1
    assert resumed.metrics.keys() == ref.keys()
    for k in ref:
        np.testing.assert_array_equal(resumed.metrics[k], ref[k], err_msg=f"{name}: {k}")


@pytest.mark.parametrize("name", ["reacher_td3", "reacher_ppo"])
def test_the_baselines_tiny_runs_play_mjx_reacher_episodes(name):
    # the contract run's own program (this file's worker holds it): TD3 and PPO on the MJX Reacher, not
    # only on tests/test_reacher_baselines.py's point mass
    exp, cfg = _tiny(name)
    assert cfg.env == "reacher", name
    m = runner.run_variant(exp, cfg, seeds=2, base_seed=0, episodes=cfg.episodes, chunk=1, ckpt_dir=None)
    ret = m.metrics["episode_return"][m.metrics["episode_done"]]
    assert ret.size >= 2 and np.all(np.isfinite(ret)) and np.all(ret < 0), name
    assert np.all(ret > -200), name  # 50 steps, reward >= -(0.4 + 2) per step
