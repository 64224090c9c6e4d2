"""The Reacher sweep with the CUDA kernel (benchmarks/studies/reacher_cuda.py): the agent's sampler takes
the kernel's steps with the variant's likelihood and prior (checked on the CPU with the kernel's contract
in XLA in its place), and ``compare`` tells a shifted run from a resampled one."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks.kernels import cuda_sarah
from benchmarks.kernels.pallas_sarah import MLPTarget
from benchmarks.studies import reacher_cuda
from lapsrl_mjx.agents import model_based
from lapsrl_mjx.data import buffer
from lapsrl_mjx.experiments import reacher
from lapsrl_mjx.settings import build

SIZES = (8, 128, 128, 4)


def _carry():
    # an agent's carry with 30 transitions in its buffer
    carry = reacher.init(jax.random.key(5), build(reacher.Config, episodes=1, episode_length=30))
    rng = np.random.default_rng(4)
    rows = {
        "x": jnp.asarray(rng.uniform(-1, 1, size=(30, 8)), jnp.float32),
        "y": jnp.asarray(0.1 * rng.normal(size=(30, 4)), jnp.float32),
    }
    return carry._replace(data=buffer.add(carry.data, rows))


def _sample(monkeypatch, options, cfg):
    monkeypatch.setattr(model_based, "kernel_options", options)
    carry = _carry()
    spec = reacher.spec(cfg)
    theta, info, _ = jax.jit(lambda k, c: model_based.posterior_sample(k, c, cfg, spec))(
        jax.random.key(6), carry
    )
    assert not bool(info["nonfinite"])
    flat = [np.ravel(a) for a in jax.tree.leaves(theta)]
    return np.concatenate(flat), np.concatenate([np.ravel(a) for a in jax.tree.leaves(carry.theta)])


def test_the_agent_s_sampler_takes_the_kernel_s_steps_with_the_variant_s_likelihood(monkeypatch):
    # the fitted-std variant's numbers (likelihood std 0.08, alpha 156.25 n), a prior std of 0.05 (its pull
    # shows in 40 steps): the kernel's steps (its XLA contract on the CPU) give the chain of the XLA steps
    # with the kernel's noise; a kernel handed the default likelihood std (0.5) or a prior std of 1 fails.
    # The XLA steps at float32, as the contract is (a GPU's default products are TF32: 6e-5 of the move)
    cfg = build(
        reacher.Config,
        episodes=1,
        fixed_steps=40,
        max_steps=40,
        likelihood_std=0.08,
        **{
            "schedule.alpha_per_n": 156.25,
            "schedule.eps": 1e6,
            "sampler.kernel": "manual_difference",
            "prior.std": 0.05,
            "model.precision": "highest",
        },
    )
    original = model_based.kernel_options

    def xla_with_the_kernel_s_noise(cfg, spec):
        target = MLPTarget(tuple(spec.sizes(cfg.model)), "tanh", cfg.likelihood_std, cfg.prior.std)
        return {**original(cfg, spec), "noise": cuda_sarah.noise(target)}

    calls = []

    def contract(*args):
        calls.append(args[-2])  # the scalars: eta, noise scale, 1/std^2, the prior's pull
        return cuda_sarah.reference(SIZES, *args)

    xla, start = _sample(monkeypatch, xla_with_the_kernel_s_noise, cfg)
    kernel, _ = _sample(monkeypatch, reacher_cuda.kernel_options(original, block=8, steps_fn=contract), cfg)
    assert calls  # the kernel's stand-in ran
    moved = np.linalg.norm(xla - start)
    assert moved > 0.1
    np.testing.assert_allclose(kernel, xla, rtol=0, atol=1e-5 * moved)
    # and with the full gradients in the kernel too (its contract: the likelihood at the variant's std)
    grads = functools.partial(cuda_sarah.grad_reference, SIZES)
    full = reacher_cuda.kernel_options(original, block=8, steps_fn=contract, full=True, grad_fn=grads)
    both, _ = _sample(monkeypatch, full, cfg)
    np.testing.assert_allclose(both, xla, rtol=0, atol=1e-5 * moved)
    # and with each full gradient's rows in 3 parts a chain (30 rows: 10 a part)
    parts = reacher_cuda.kernel_options(original, steps_fn=contract, full=True, grad_fn=grads, splits=3)
    cut, _ = _sample(monkeypatch, parts, cfg)
    np.testing.assert_allclose(cut, xla, rtol=0, atol=1e-5 * moved)


def test_a_group_s_variants_trace_their_likelihood_std_through_the_kernel(monkeypatch):
    # the sweep runs its variants as one program, the likelihood std a traced number under vmap: the kernel's
    # loops (its stand-ins here) take it as an argument, and each variant's chain is the one it runs alone
    from lapsrl_mjx import settings

    cfg = build(
        reacher.Config,
        episodes=1,
        fixed_steps=40,
        max_steps=40,
        **{"schedule.alpha_per_n": 156.25, "schedule.eps": 1e6, "sampler.kernel": "manual_difference"},
    )
    grads = functools.partial(cuda_sarah.grad_reference, SIZES)
    steps = functools.partial(cuda_sarah.reference, SIZES)
    options = reacher_cuda.kernel_options(
        model_based.kernel_options, steps_fn=steps, full=True, grad_fn=grads
    )
    alone = [
        _sample(monkeypatch, options, settings.with_unchecked(cfg, {"likelihood_std": s}))[0]
        for s in (0.5, 0.08)
    ]
    carry, spec = _carry(), reacher.spec(cfg)

    def one(c, std):
        theta, _, _ = model_based.posterior_sample(
            jax.random.key(6), c, settings.with_unchecked(cfg, {"likelihood_std": std}), spec
        )
        return jnp.concatenate([jnp.ravel(a) for a in jax.tree.leaves(theta)])

    both = jax.jit(jax.vmap(one))(jax.tree.map(lambda a: jnp.stack([a, a]), carry), jnp.asarray([0.5, 0.08]))
    assert np.linalg.norm(alone[0] - alone[1]) > 0.1  # the two stds give two chains
    for got, want in zip(np.asarray(both), alone, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-5 * np.linalg.norm(want))


def test_the_kernel_is_not_asked_for_with_xla_s_gradients_or_another_prior():
    options = reacher_cuda.kernel_options(model_based.kernel_options, steps_fn=lambda *a: None)
    cfg = build(reacher.Config, episodes=1, **{"sampler.kernel": "xla"})
    assert options(cfg, reacher.spec(cfg)) == {}
    mixture = build(
        reacher.Config, episodes=1, **{"sampler.kernel": "manual_difference", "prior.kind": "mixture"}
    )
    with pytest.raises(ValueError, match="Gaussian prior"):
        options(mixture, reacher.spec(mixture))


def _folder(root, name, values):
    (root / name).mkdir(parents=True)
    np.savez(root / name / "metrics.npz", **values)


def test_compare_flags_a_shifted_run_and_not_a_resampled_one(tmp_path):
    rng = np.random.default_rng(0)

    def draws(shift=0.0):
        return {m: rng.normal(shift, 1.0, size=(50, 100)) for m in reacher_cuda.METRICS}

    record = draws()
    record["return"][3, 9] = np.nan  # a seed without a value at episode 10: left out there
    _folder(tmp_path / "record", "a", record)
    _folder(tmp_path / "same", "a", draws())
    _folder(tmp_path / "shifted", "a", draws(shift=2.0))
    same = reacher_cuda.compare(tmp_path / "record", tmp_path / "same")
    shifted = reacher_cuda.compare(tmp_path / "record", tmp_path / "shifted")
    assert len(same) == len(shifted) == 3 * 3
    assert same[0]["record"][2] == 49 and same[0]["run"][2] == 50  # return, episode 10
    assert sum(abs(r["z"]) > reacher_cuda.BEYOND for r in same) <= 2
    assert all(r["z"] > 4 for r in shifted)  # a shift of 2 is 10 combined standard errors at 50 seeds


def test_compare_joins_a_run_s_seed_ranges(tmp_path):
    # a run in two seed ranges (V.seeds_0_3, V.seeds_3_5) against the record's merged folder: the seeds in
    # order, all five counted; the record's own seed-range folders are not read
    values = {m: np.arange(5 * 12, dtype=float).reshape(5, 12) for m in reacher_cuda.METRICS}
    _folder(tmp_path / "record", "a", values)
    _folder(tmp_path / "record", "a.seeds_0_3", {m: v[:3] + 100.0 for m, v in values.items()})
    _folder(tmp_path / "run", "a.seeds_3_5", {m: v[3:] for m, v in values.items()})
    _folder(tmp_path / "run", "a.seeds_0_3", {m: v[:3] for m, v in values.items()})
    rows = reacher_cuda.compare(tmp_path / "record", tmp_path / "run", episodes=(1, 12))
    assert len(rows) == 3 * 2
    for r in rows:
        assert r["run"] == r["record"] and r["run"][2] == 5 and r["z"] == 0.0
        assert r["paired"] == [0.0, 0.0, 5] and r["z_paired"] == 0.0  # each seed against itself


def test_compare_takes_a_record_of_seed_ranges_from_seed_0(tmp_path):
    # another run as the record (no merged folder): its ranges joined, seed i its row i; a gap refused
    values = {m: np.arange(4 * 12, dtype=float).reshape(4, 12) for m in reacher_cuda.METRICS}
    for a, b in ((0, 2), (2, 4)):
        _folder(tmp_path / "record", f"a.seeds_{a}_{b}", {m: v[a:b] for m, v in values.items()})
    _folder(tmp_path / "run", "a.seeds_1_4", {m: v[1:] + 1.0 for m, v in values.items()})
    rows = reacher_cuda.compare(tmp_path / "record", tmp_path / "run", episodes=(12,))
    assert [r["record"][2] for r in rows] == [4] * 3
    assert all(r["paired"] == [1.0, 0.0, 3] for r in rows)  # seeds 1-3 against their own rows
    _folder(tmp_path / "gap", "a.seeds_1_4", {m: v[1:] for m, v in values.items()})
    with pytest.raises(ValueError, match="cover seeds 0..2"):
        reacher_cuda.compare(tmp_path / "gap", tmp_path / "run", episodes=(12,))


def test_the_paired_difference_takes_each_seed_against_itself(tmp_path):
    # each seed has its own level in both runs (the same start states); a shift of 0.3 under a spread of
    # 10 between seeds: the difference of the means cannot see it, the seed-by-seed difference can, if the
    # run's seeds are numbered right
    rng = np.random.default_rng(2)
    level = rng.normal(0.0, 10.0, size=(50, 1))
    record = {m: level + rng.normal(0.0, 0.1, (50, 100)) for m in reacher_cuda.METRICS}
    run = {m: level + 0.3 + rng.normal(0.0, 0.1, (50, 100)) for m in reacher_cuda.METRICS}
    _folder(tmp_path / "record", "a", record)
    for a, b in ((20, 30), (40, 50)):
        _folder(tmp_path / "run", f"a.seeds_{a}_{b}", {m: v[a:b] for m, v in run.items()})
    _folder(tmp_path / "misnumbered", "a.seeds_0_10", {m: v[20:30] for m, v in run.items()})
    rows = reacher_cuda.compare(tmp_path / "record", tmp_path / "run")
    wrong = reacher_cuda.compare(tmp_path / "record", tmp_path / "misnumbered")
    for r, w in zip(rows, wrong, strict=True):
        assert r["paired"][2] == 20 and abs(r["paired"][0] - 0.3) < 0.1
        assert abs(r["z"]) < 2 < 5 < r["z_paired"]
        assert abs(w["z_paired"]) < 3 and w["paired"][1] > 1.0  # the seeds' spread is back
    # by chance, |t| > 2 with 19 degrees of freedom: 6.0% of the rows
    assert reacher_cuda.expected_beyond(rows, "z_paired") == pytest.approx(len(rows) * 0.0600, rel=1e-3)


def test_compare_refuses_runs_it_cannot_compare(tmp_path):
    values = {m: np.zeros((5, 20)) for m in reacher_cuda.METRICS}
    _folder(tmp_path / "record", "a", values)
    _folder(tmp_path / "other", "b", values)
    with pytest.raises(ValueError, match="both"):
        reacher_cuda.compare(tmp_path / "record", tmp_path / "other")
    _folder(tmp_path / "run", "a", values)
    with pytest.raises(ValueError, match="episode 50"):
        reacher_cuda.compare(tmp_path / "record", tmp_path / "run", episodes=(10, 50))
    with pytest.raises(ValueError, match="reward"):
        reacher_cuda.compare(tmp_path / "record", tmp_path / "run", episodes=(10,), metrics=("reward",))
    assert reacher_cuda.main(["compare", str(tmp_path / "record"), str(tmp_path / "other")]) == 2
    _folder(tmp_path / "later", "a.seeds_3_6", {m: np.zeros((3, 20)) for m in reacher_cuda.METRICS})
    with pytest.raises(ValueError, match="seed 5"):  # the record holds seeds 0..4
        reacher_cuda.compare(tmp_path / "record", tmp_path / "later", episodes=(10,))
    _folder(tmp_path / "later", "a.seeds_2_4", {m: np.zeros((2, 20)) for m in reacher_cuda.METRICS})
    with pytest.raises(ValueError, match="seed 3 is in two"):  # 2:4 overlaps 3:6
        reacher_cuda.compare(tmp_path / "record", tmp_path / "later", episodes=(10,))
    _folder(tmp_path / "early", "a.seeds_0_2", {m: np.zeros((2, 20)) for m in reacher_cuda.METRICS})
    _folder(tmp_path / "early", "a.seeds_2_4", {m: np.zeros((2, 12)) for m in reacher_cuda.METRICS})
    with pytest.raises(ValueError, match="different episodes"):  # a range stopped at episode 12
        reacher_cuda.compare(tmp_path / "record", tmp_path / "early", episodes=(10,))


def test_compare_prints_its_table(tmp_path, capsys):
    rng = np.random.default_rng(1)
    for run in ("record", "run"):
        _folder(tmp_path / run, "a", {m: rng.normal(size=(8, 100)) for m in reacher_cuda.METRICS})
    out = tmp_path / "rows.json"
    assert (
        reacher_cuda.main(["compare", str(tmp_path / "record"), str(tmp_path / "run"), "--out", str(out)])
        == 0
    )
    text = capsys.readouterr().out
    assert "| a | model_error | 100 |" in text and "of 9 differences of the means beyond 2" in text
    assert "of 9 paired differences beyond 2" in text
    assert out.exists()


def test_run_is_lapsrl_mjx_run_with_the_kernel_in_the_agent(monkeypatch):
    from lapsrl_mjx import cli

    seen = {}
    original = model_based.kernel_options
    monkeypatch.setattr(model_based, "kernel_options", original)  # restored after the test

    def main(argv):
        seen["argv"] = argv
        return 0

    monkeypatch.setattr(cli, "main", main)
    argv = ["sweeps/reacher.toml", "--out", "results/cuda", "--seed-range", "0:25"]
    monkeypatch.setattr(jax, "default_backend", lambda: "cpu")
    assert reacher_cuda.main(["run", *argv]) == 2 and not seen  # off a GPU: refused, nothing run
    assert reacher_cuda.main(["run", *argv, "--noise-only"]) == 0 and seen  # the XLA step: runs anywhere
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    cfg = build(reacher.Config, episodes=1, **{"sampler.kernel": "manual_difference"})
    for extra, full in (([], False), (["--full-gradient"], True)):
        monkeypatch.setattr(model_based, "kernel_options", original)
        assert reacher_cuda.main(["run", *argv, *extra]) == 0
        assert seen["argv"] == ["run", *argv]  # lapsrl-mjx run's own arguments
        options = model_based.kernel_options(cfg, reacher.spec(cfg))
        assert "inner" in options and "noise" in options
        # the full gradients: the kernel's with --full-gradient, else the hand-written one's
        assert options["loglik_grad"].__qualname__.startswith("full_gradient.") == full
    # --full-splits, --block and --define: one launch of the buffer's rows in 5 parts, 72 steps a launch,
    # the steps kernel's cluster build
    blocks, defines = [], []
    inner = cuda_sarah.inner

    def recorded(*args, **kwargs):
        blocks.append(kwargs.get("block"))
        defines.append(kwargs.get("defines"))
        return inner(*args, **kwargs)

    monkeypatch.setattr(cuda_sarah, "inner", recorded)
    monkeypatch.setattr(model_based, "kernel_options", original)
    extra = ["--full-gradient", "--full-splits", "5", "--block", "72", "--define", "SARAH_CLUSTER"]
    assert reacher_cuda.main(["run", *argv, *extra]) == 0 and seen["argv"] == ["run", *argv]
    options = model_based.kernel_options(cfg, reacher.spec(cfg))
    assert options["grad_block"] is None and blocks == [72] and defines == [("SARAH_CLUSTER",)]
    assert options["loglik_grad"].__qualname__.startswith("full_gradient.")
    # --noise-only: the XLA step's gradients with the kernel's noise, no kernel
    monkeypatch.setattr(model_based, "kernel_options", original)
    assert reacher_cuda.main(["run", *argv, "--noise-only"]) == 0
    options = model_based.kernel_options(cfg, reacher.spec(cfg))
    assert set(options) == set(original(cfg, reacher.spec(cfg))) | {"noise"}
    assert options["noise"].__qualname__.startswith("noise.")
    # no full gradient; no steps; a kernel's option without the kernel
    bad_args = (["--full-splits", "5"], ["--full-gradient", "--block", "0"])
    for bad in (*bad_args, ["--noise-only", "--block", "72"]):
        monkeypatch.setattr(model_based, "kernel_options", original)
        assert reacher_cuda.main(["run", *argv, *bad]) == 2
    with pytest.raises(ValueError, match="full=True"):
        cuda_sarah.sample_options(MLPTarget(SIZES, "tanh", 0.5, 1.0), splits=5)
