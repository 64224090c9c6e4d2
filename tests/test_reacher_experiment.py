"""The LaPSRL Reacher experiment on the CPU: jit + vmap over 2 seeds, checkpoint and bit-identical resume,
the initial states shared with the oracle, and the sweep loader's refusals.

Kept tiny (episodes of 5 steps, iCEM with horizon 3 and 8 sequences, a 2x8 network, 40 SARAH-LD steps):
the cost is compiling the MJX step, once per ``run_variant`` call.
"""

import jax
import numpy as np
import pytest
from conftest import ROOT

from lapsrl_mjx import experiments, mesh, programs, runner, sweeps
from lapsrl_mjx.experiments import keys as episode_keys
from lapsrl_mjx.experiments import reacher
from lapsrl_mjx.experiments import reacher_oracle as ro
from lapsrl_mjx.settings import build

TINY = {k: v for k, v in reacher.TINY.items() if k != "episodes"}  # the contract test's settings
EPISODES, SEEDS = reacher.TINY["episodes"], 2


def _run(ckpt, **kw):
    cfg = build(reacher.Config, episodes=EPISODES, **TINY)
    return runner.run_variant(
        reacher.EXPERIMENT, cfg, seeds=SEEDS, base_seed=3, episodes=EPISODES, chunk=1, ckpt_dir=ckpt, **kw
    )


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("reacher")
    ref = _run(tmp / "ref")
    part = _run(tmp / "ck", stop_after_chunks=1)
    resumed = _run(tmp / "ck", resume=True)
    return ref, part, resumed


def test_runs_vmapped_and_resumes_bit_identically(runs):
    ref, part, resumed = runs
    assert experiments.get("reacher") is reacher.EXPERIMENT
    m = ref.metrics
    assert m["return"].shape == (SEEDS, EPISODES) and m["rewards"].shape == (SEEDS, EPISODES, 5)
    np.testing.assert_array_equal(m["num_data"], [[0, 5, 10]] * SEEDS)
    # no Langevin steps on the empty buffer; the fixed number afterwards
    np.testing.assert_array_equal(m["langevin_steps"], [[0, 40, 40]] * SEEDS)
    assert not m["nonfinite"].any()
    assert np.all(np.isfinite(m["return"])) and np.all(np.isfinite(m["train_nll"][:, 1:]))
    assert "regret" not in m and "oracle_return" not in m  # the oracle sweep's (regret_vs_oracle)
    np.testing.assert_allclose(m["rewards"].sum(-1), m["return"], rtol=1e-5)
    assert not np.allclose(m["init_qpos"][0], m["init_qpos"][1])
    assert part.metrics["return"].shape == (SEEDS, 1) and resumed.resumed_from == 1
    for k in m:
        np.testing.assert_array_equal(resumed.metrics[k], m[k], err_msg=k)
    summary = reacher.EXPERIMENT.summary(m, build(reacher.Config, episodes=EPISODES, **TINY))
    np.testing.assert_allclose(summary["return (all episodes)"], m["return"].mean(), rtol=1e-6)
    assert summary["regret vs oracle mean (last tenth)"] == pytest.approx(
        summary["oracle mean return"] - summary["return (last tenth)"]
    )
    assert len(reacher.EXPERIMENT.panels(m, build(reacher.Config, episodes=EPISODES, **TINY))) == 4


def test_oracle_meets_the_agents_initial_states(runs, monkeypatch, request):
    """The oracle's episodes reset from the shared key: same initial states as the agent's for each seed
    and episode, whatever the number of episodes (the oracle runs 4 here, the agent 3). Its planning is
    stubbed out (only the reset is under test), so the MJX step is not compiled again."""
    ref, _, _ = runs

    def no_planning(key, state, cfg):
        z = jax.numpy.zeros(cfg.episode_length)
        return z, z, z, state

    monkeypatch.setattr(ro, "rollouts", no_planning)
    # the runner keeps compiled programs for the process: none traced with the real rollouts now,
    # none with the stub after this test
    programs.forget()
    request.addfinalizer(programs.forget)
    cfg = build(ro.Config, episodes=4, episode_length=5)
    oracle = runner.run_variant(
        ro.EXPERIMENT, cfg, seeds=SEEDS, base_seed=3, episodes=4, chunk=4, ckpt_dir=None
    )
    for k in ("init_qpos", "init_qvel"):  # two programs: the same draws to float32 rounding
        np.testing.assert_allclose(
            oracle.metrics[k][:, :EPISODES], ref.metrics[k], rtol=0, atol=1e-6, err_msg=k
        )
    regret = ro.regret_vs_oracle(ref.metrics, oracle.metrics)
    np.testing.assert_allclose(regret, -ref.metrics["return"])  # the stub's return is 0
    # the helper itself: one key per (seed, episode), not a function of anything else
    keys = mesh.seed_keys(3, SEEDS)
    k0 = episode_keys.reset_key(keys[1], 2)
    assert not np.array_equal(
        jax.random.key_data(k0), jax.random.key_data(episode_keys.reset_key(keys[1], 1))
    )
    other = dict(ref.metrics, init_qpos=ref.metrics["init_qpos"] + 0.01)
    with pytest.raises(ValueError, match="init_qpos"):
        ro.regret_vs_oracle(other, oracle.metrics)


def test_sweep_file_loads_and_bad_values_are_refused():
    sweep = sweeps.load(ROOT / "sweeps" / "reacher.toml")
    assert sweep.experiment == "reacher" and sweep.seeds == 50 and sweep.episodes >= 100
    assert set(sweep.variants) >= {"paper_alpha_10000n", "paper_alpha_100000n"}
    for name, cfg in sweep.variants.items():
        spec = reacher.spec(cfg)  # the action box is the MJX Reacher's: Reacher-v5's [-1, 1] per motor
        assert (spec.action_low, spec.action_high) == ((-1.0, -1.0), (1.0, 1.0))
        p = cfg.planner.config(spec.action_low, spec.action_high)
        assert (p.iterations, p.population, p.num_elites, p.action_dim) == (8, 48, 5, 2)
        assert (cfg.model.hidden, cfg.model.layers, cfg.schedule.fixed_steps) == (128, 2, 150_000)
        # the paper's likelihood std, but in the variant beyond the paper (fitted to the residuals)
        assert cfg.likelihood_std == (0.08 if name == "beyond_paper_fitted_std" else 0.5), name
        assert cfg.capacity == sweep.episodes * 50
    assert sweep.variants["paper_alpha_10000n"].schedule.alpha_per_n == 1e4
    assert sweep.variants["paper_alpha_100000n"].schedule.alpha_per_n == 1e5
    for bad, what in [
        ("horizon=1", "horizon"),
        ("population=2", "population"),
        ("hidden=0", "hidden"),
        ("layers=9", "layers"),
        ("elites=60", "elites"),
        ("activation='sigmoid'", "activation"),
        ("step_size=-1.0", "step_size"),
        # the old spelling of "Algorithm 3 decides": refused with the word to write instead
        ("step_size=0.0", "step_size: must be in .* or one of 'algorithm3', got 0.0"),
        ("step_size='auto'", "algorithm3"),
    ]:
        with pytest.raises(sweeps.SweepError, match=what):
            sweeps.load(ROOT / "sweeps" / "reacher.toml", [bad])
    fixed = sweeps.load(ROOT / "sweeps" / "reacher.toml", ["step_size=0.001"]).variants["paper_alpha_10000n"]
    assert fixed.schedule.step_size == 0.001
    assert sweep.variants["paper_alpha_10000n"].schedule.step_size == "algorithm3"
