"""Cartpole experiment: sweep file, episode mechanics (alive mask, buffer, fallback) and the CLI end to end.

Kept small for a shared CPU: 2 seeds, 2-3 episodes, a SARAH-LD cap of 50 steps.
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx import cli, experiments, sweeps
from lapsrl_mjx.experiments import cartpole as cp
from lapsrl_mjx.settings import build

ROOT = Path(__file__).resolve().parents[1]


def test_sweep_file_holds_the_paper_settings():
    sweep = sweeps.load(ROOT / "sweeps" / "cartpole.toml")
    assert sweep.experiment == "cartpole" and sweep.seeds == 50
    assert experiments.get("cartpole") is cp.EXPERIMENT
    v = sweep.variants
    paper = {"lapsrl_100n", "lapsrl_1000n", "lapsrl_10000n", "lapsrl_bimodal", "psrl"}
    assert set(v) == paper | {"lapsrl_n"}  # lapsrl_n: beyond the paper (alpha = n, docs/experiments.md)
    assert v["lapsrl_n"].schedule.alpha_per_n == 1.0 and v["lapsrl_n"].sampler.max_steps == 100_000
    assert all(v[n].sampler.max_steps == 20_000 for n in paper)
    alphas = [v[f"lapsrl_{a}n"].schedule.alpha_per_n for a in (100, 1000, 10000)]
    assert alphas == [100.0, 1000.0, 10000.0]
    for cfg in v.values():
        assert cfg.likelihood_std == 0.5 and cfg.horizon == 200 and cfg.capacity == sweep.episodes * 200
        assert cfg.init == "standard_normal" and cfg.schedule.L == "alpha/n" and cfg.schedule.log_term == "n"
        assert cfg.sampler.epoch_length == "sqrt_capacity"  # one m for every seed (docs/experiments.md)
    mix = v["lapsrl_bimodal"].prior.record()
    assert mix.weights == (0.5, 0.5) and mix.means == (0.0, 1.0) and mix.stds == (1.0, 0.5)  # N(1, 0.25)
    assert v["psrl"].agent == "psrl" and v["psrl"].prior.record() == (0.0, 1.0)


def test_episode_buffer_alive_mask_and_fallback():
    """One PSRL and one forced-fallback episode: only alive steps are stored, metrics consistent."""
    cfg = build(cp.Config, episodes=2, agent="psrl")
    carry = cp.init(jax.random.key(0), cfg)
    carry, m = jax.jit(lambda c: cp.episode(c, cfg))(carry)
    length = int(m["length"])
    assert 1 <= length <= 200 and int(carry.data.count) == length and int(m["num_data"]) == 0
    assert bool(m["solved"]) == (length == 200)
    # stored transitions are exactly the env's: s_next = dynamics(s, a) for every stored row
    from lapsrl_mjx.envs.cartpole import CartpoleParams, dynamics

    rows = jax.tree.map(lambda x: x[:length], carry.data.data)
    pred = jax.vmap(dynamics, in_axes=(0, 0, None))(rows["s"], rows["a"], CartpoleParams())
    np.testing.assert_allclose(np.asarray(pred), np.asarray(rows["s_next"]), rtol=1e-6, atol=1e-6)
    assert float(jnp.max(jnp.abs(rows["a"]))) <= 1.0
    np.testing.assert_array_equal(np.asarray(carry.data.data["s"][length:]), 0.0)  # untouched padding
    # an unstabilisable sampled model (B = 0, unstable A): fallback flag, zero gain, no NaN
    K, ok = cp.plan({"A": 1.5 * jnp.eye(4), "B": jnp.zeros((4, 1))}, cfg)
    assert not bool(ok) and bool(jnp.all(K == 0))
    # the zero gain (the fallback) fails quickly; the rollout stays finite
    rows, alive, terminated = cp.rollout(jax.random.key(1), K, cfg)
    assert bool(terminated) and int(alive.sum()) < 200
    assert bool(jnp.all(jnp.isfinite(rows["s_next"])))


def _cli(*args):
    """``lapsrl-mjx ARGS`` in this process (same parser and code path; saves a jax import per call)."""
    assert cli.main(list(args)) == 0


def test_cli_short_sweep_end_to_end(tmp_path, capsys):
    """``lapsrl-mjx run`` (2 seeds, 3 episodes, cap 50 steps) then ``lapsrl-mjx report``.

    One variant (LaPSRL, bimodal prior) to keep compile time down; the PSRL episode is covered above.
    """
    res = tmp_path / "results"
    _cli(
        "run",
        str(ROOT / "sweeps" / "cartpole.toml"),
        "--seeds",
        "2",
        "--set",
        "episodes=3",
        "--set",
        "chunk=3",
        "--set",
        "max_steps=50",
        "--variants",
        "lapsrl_bimodal",
        "--out",
        str(res),
        "--checkpoints",
        str(tmp_path / "ckpt"),
        "--no-report",
        "--quiet",
    )
    capsys.readouterr()
    _cli("report", str(res / "cartpole"))
    out = capsys.readouterr()
    assert (res / "cartpole" / "cartpole.png").exists() and (res / "cartpole" / "summary.md").exists()
    assert "lapsrl_bimodal" in out.out and "cap bound" in out.out
    m = dict(np.load(res / "cartpole" / "lapsrl_bimodal" / "metrics.npz"))
    for key in ("length", "solved", "fallback", "grad_evals", "capped", "langevin_steps"):
        assert m[key].shape == (2, 3), key
    assert np.all(m["langevin_steps"] <= 50) and m["capped"][:, 1:].all()  # n >= 1 episode: the cap binds
    assert np.all(m["grad_evals"][:, 1:] > 0)  # episode 1 has no data: the chain targets the prior
    assert np.all((1 <= m["length"]) & (m["length"] <= 200))
    summary = json.loads((res / "cartpole" / "lapsrl_bimodal" / "summary.json").read_text())["summary"]
    assert 0.0 <= summary["fallback (share)"] <= 1.0 and summary["cap bound (share)"] >= 2 / 3
