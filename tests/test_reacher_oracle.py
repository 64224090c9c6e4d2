"""The Reacher oracle (iCEM in the true MJX dynamics) beats a random policy by a wide margin.

Kept tiny for CPU (the experiment's TINY settings): 2 seeds, two episodes of 15 steps, iCEM with
horizon 10, 3 iterations, 16 sequences, 4 elites (about 800 env steps per plan instead of the paper
settings' 11,760). Compiling the MJX step twice (planner rollout and execution) dominates: 1-2 minutes
on a loaded 2-core CPU; the run itself takes about a second.
"""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx import experiments, runner, sweeps
from lapsrl_mjx.experiments import reacher_oracle as ro
from lapsrl_mjx.settings import build

ROOT = Path(__file__).resolve().parents[1]


def test_sweep_file_loads_and_holds_the_paper_settings():
    sweep = sweeps.load(ROOT / "sweeps" / "reacher_oracle.toml")
    assert sweep.experiment == "reacher_oracle" and sweep.seeds == 50
    env = ro.environment()
    for cfg in sweep.variants.values():
        planner = cfg.planner.config(env.action_low, env.action_high)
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


def test_a_chunk_s_episodes_at_once_are_the_episodes_one_after_another():
    # chunk 1 runs the contract's program (groups of one episode); chunk 2 plans both episodes of a seed
    # in one batch: the same episodes to float32 tolerance; another base seed moves them far beyond it
    from programs import assert_moved, assert_same_function

    cfg = build(ro.Config, **ro.TINY)
    one = runner.run_variant(ro.EXPERIMENT, cfg, seeds=2, base_seed=0, episodes=2, chunk=1, ckpt_dir=None)
    both = runner.run_variant(ro.EXPERIMENT, cfg, seeds=2, base_seed=0, episodes=2, chunk=2, ckpt_dir=None)
    for k, v in one.metrics.items():
        assert_same_function(both.metrics[k], v, err_msg=k)
    other = runner.run_variant(ro.EXPERIMENT, cfg, seeds=2, base_seed=1, episodes=2, chunk=2, ckpt_dir=None)
    assert_moved(other.metrics["return"], both.metrics["return"])


def test_independent_episodes_draw_the_keys_of_sequential_episodes(monkeypatch):
    # the episode itself stubbed (no MJX): each episode's planner key, index and seed key, and the carry
    # after the chunk, are those of as many calls of episode(); groups of 3 for 6 episodes, 1 for 7
    def stub(seed_key, k_run, index, cfg):
        return {"k_run": jax.random.key_data(k_run), "index": index, "seed": jax.random.key_data(seed_key)}

    monkeypatch.setattr(ro, "_one_episode", stub)
    cfg = build(ro.Config, **ro.TINY)
    assert [ro.group_size(n, 3) for n in (6, 7, 1)] == [3, 1, 1] and ro.group_size(100) == 10
    for length in (6, 7):
        carry = ro.init(jax.random.key(3), cfg)._replace(episode=jnp.asarray(4, jnp.int32))
        got_carry, got = ro.independent_episodes(carry, cfg, length)
        want = []
        for _ in range(length):
            carry, m = ro.episode(carry, cfg)
            want.append(m)
        for k in got:
            np.testing.assert_array_equal(np.asarray(got[k]), np.stack([np.asarray(w[k]) for w in want]))
        np.testing.assert_array_equal(jax.random.key_data(got_carry.key), jax.random.key_data(carry.key))
        assert int(got_carry.episode) == int(carry.episode) == 4 + length
