"""Runner: interrupted-and-resumed runs are bit-identical; sharded runs equal one-device runs."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from conftest import ROOT, run_cli

from lapsrl_mjx import runner, settings, sweeps
from lapsrl_mjx.experiments import bandit

SMALL = ["episodes=6", "chunk=1", "max_steps=300"]


def _cfg():
    return sweeps.load(ROOT / "sweeps/bandit.toml", SMALL, only=["lapsrl_gaussian"]).variants[
        "lapsrl_gaussian"
    ]


def _run(tmp_path, cfg=None, **kw):
    cfg = _cfg() if cfg is None else cfg
    return runner.run_variant(
        bandit.EXPERIMENT, cfg, seeds=3, base_seed=7, episodes=6, chunk=2, ckpt_dir=tmp_path, **kw
    )


def test_resume_in_process_is_bit_identical(tmp_path):
    ref = _run(tmp_path / "ref").metrics
    part = _run(tmp_path / "ck", stop_after_chunks=1)
    assert part.metrics["regret"].shape == (3, 2)
    resumed = _run(tmp_path / "ck", resume=True)
    assert resumed.resumed_from == 2
    for k in ref:
        np.testing.assert_array_equal(resumed.metrics[k], ref[k], err_msg=k)


def test_a_run_lists_each_call_s_episodes_and_machine_across_resumes(tmp_path):
    from lapsrl_mjx import checkpointing, results

    part = _run(tmp_path, stop_after_chunks=1)
    resumed = _run(tmp_path, resume=True)
    here = results.device_info()
    assert [(c["from"], c["to"]) for c in part.calls] == [(0, 2)]
    assert [(c["from"], c["to"]) for c in resumed.calls] == [(0, 2), (2, 6)]
    assert all(c["device"] == here and c["wall_time_s"] > 0 for c in resumed.calls)
    # the first call's entry read back from its checkpoint (its wall time as it was when that was saved)
    first = resumed.calls[0]
    assert {**first, "wall_time_s": 0} == {**part.calls[0], "wall_time_s": 0}
    assert 0 < first["wall_time_s"] <= part.calls[0]["wall_time_s"]
    saved = checkpointing.Checkpoints(tmp_path)
    assert [(c["from"], c["to"]) for c in saved.read_meta(6)["calls"]] == [(0, 2), (2, 6)]
    saved.close()
    # a resume with nothing left to run adds no call
    assert [(c["from"], c["to"]) for c in _run(tmp_path, resume=True).calls] == [(0, 2), (2, 6)]


def test_existing_checkpoint_needs_resume_and_matching_config(tmp_path):
    _run(tmp_path, stop_after_chunks=1)
    with pytest.raises(runner.CheckpointMismatch, match="--resume"):
        _run(tmp_path)
    other = runner.run_variant
    with pytest.raises(runner.CheckpointMismatch, match="different configuration"):
        other(
            bandit.EXPERIMENT,
            _cfg(),
            seeds=4,
            base_seed=7,
            episodes=6,
            chunk=2,
            ckpt_dir=tmp_path,
            resume=True,
        )


def test_fingerprint_covers_the_whole_config_and_refuses_another_schema(tmp_path, monkeypatch):
    cfg = _cfg()
    fp = runner.fingerprint(bandit.EXPERIMENT, cfg, 3, 7, 3)
    assert fp["schema"] == runner.FINGERPRINT_SCHEMA and fp["config"] == settings.to_dict(cfg)
    capped = runner.fingerprint(bandit.EXPERIMENT, settings.update(cfg, max_steps=77), 3, 7, 3)
    assert capped["config"]["sampler"]["max_steps"] == 77 and capped["hash"] != fp["hash"]
    sliced = runner.fingerprint(bandit.EXPERIMENT, cfg, 3, 7, 3, seed_start=3)
    assert sliced["hash"] != fp["hash"]
    _run(tmp_path, stop_after_chunks=1)
    with pytest.raises(runner.CheckpointMismatch, match="different configuration"):
        _run(tmp_path, settings.update(_cfg(), max_steps=77), resume=True)
    # a checkpoint written under another schema (another version of the package) is refused by its number
    monkeypatch.setattr(runner, "FINGERPRINT_SCHEMA", runner.FINGERPRINT_SCHEMA + 1)
    with pytest.raises(
        runner.CheckpointMismatch,
        match=rf"fingerprint schema {runner.FINGERPRINT_SCHEMA - 1} \(another version.*--fresh",
    ):
        _run(tmp_path, resume=True)


def test_seed_results_do_not_depend_on_seed_count():
    a = runner.run_variant(
        bandit.EXPERIMENT, _cfg(), seeds=2, base_seed=7, episodes=6, chunk=3, ckpt_dir=None
    )
    b = runner.run_variant(
        bandit.EXPERIMENT, _cfg(), seeds=5, base_seed=7, episodes=6, chunk=6, ckpt_dir=None
    )
    np.testing.assert_array_equal(a.metrics["arm"], b.metrics["arm"][:2])
    np.testing.assert_allclose(a.metrics["theta"], b.metrics["theta"][:2], rtol=1e-6)


def _npz(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def test_kill_9_then_resume_matches_uninterrupted(tmp_path):
    args = [
        "run",
        "sweeps/bandit.toml",
        "--variants",
        "lapsrl_gaussian",
        "--seeds",
        "2",
        "--quiet",
        "--no-report",
        *sum((["--set", s] for s in ["episodes=8", "chunk=1", "max_steps=400"]), []),
    ]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    ref = subprocess.run(
        [
            sys.executable,
            "-m",
            "lapsrl_mjx",
            *args,
            "--out",
            tmp_path / "ref",
            "--checkpoints",
            tmp_path / "ref_ck",
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )
    assert ref.returncode == 0, ref.stderr
    chunk_lines = [ln for ln in ref.stderr.splitlines() if ln.startswith("lapsrl_gaussian: ")]
    assert [ln.split()[1] for ln in chunk_lines] == [
        f"{i}/8" for i in range(1, 9)
    ]  # --quiet: a line per chunk
    ck = tmp_path / "ck" / "bandit" / "lapsrl_gaussian"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "lapsrl_mjx",
            *args,
            "--out",
            tmp_path / "out",
            "--checkpoints",
            tmp_path / "ck",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 300
    while time.time() < deadline:  # kill once a few steps are saved, mid-run
        steps = [p.name for p in ck.glob("*") if p.name.isdigit()] if ck.exists() else []
        if len(steps) >= 1 and max(map(int, steps)) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    saved = max(int(p.name) for p in ck.glob("*") if p.name.isdigit())
    assert saved < 8, "the run finished before it could be killed"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "lapsrl_mjx",
            *args,
            "--resume",
            "--out",
            tmp_path / "out",
            "--checkpoints",
            tmp_path / "ck",
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "out" / "bandit" / "lapsrl_gaussian" / "summary.json").read_text())
    assert 0 < summary["resumed_from"] < 8
    assert len(summary["chunk_times_s"]) == 8  # the chunks before the kill come from the checkpoint
    rep = run_cli("report", tmp_path / "out" / "bandit", check=True)
    total = sum(summary["chunk_times_s"])
    assert f"(resumed at episode {summary['resumed_from']}; chunks {total:.1f} s in all) |" in rep.stdout
    a = _npz(tmp_path / "ref" / "bandit" / "lapsrl_gaussian" / "metrics.npz")
    b = _npz(tmp_path / "out" / "bandit" / "lapsrl_gaussian" / "metrics.npz")
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


SHARD_SCRIPT = textwrap.dedent("""
    import sys, jax, numpy as np
    from lapsrl_mjx import runner, sweeps
    from lapsrl_mjx.experiments import bandit
    ndev = int(sys.argv[1])
    assert len(jax.devices()) == ndev, jax.devices()
    def same(a, b, msg):  # tests/programs.py's rule (this script runs in a subprocess)
        if a.dtype.kind in "biu":
            np.testing.assert_array_equal(a, b, err_msg=msg)
        else:
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6, err_msg=msg)
    sw = sweeps.load("sweeps/bandit.toml", ["episodes=4", "max_steps=300"], only=["psrl", "lapsrl_bimodal"])
    def run(cfg, seeds, devices):
        return runner.run_variant(bandit.EXPERIMENT, cfg, seeds=seeds, base_seed=0, episodes=4, chunk=2,
                                  ckpt_dir=None, devices=devices).metrics
    for name, cfg in sw.variants.items():
        # (a) same per-device batch: seeds 0..1 of a 2-per-device sharded run equal a one-device run of
        #     2 seeds (decisions exactly, floats to float32 rounding: the partitioned program is another
        #     program); another seed's sample is far beyond that tolerance
        ref = run(cfg, 2, jax.devices()[:1])
        sharded = run(cfg, 2 * ndev, jax.devices())
        for k in ref:
            same(ref[k], sharded[k][:2], f"{name} {k}")
        excess = np.max(np.abs(ref["theta"][1] - ref["theta"][0]) / (1e-6 + 1e-5 * np.abs(ref["theta"][0])))
        assert excess > 100, (name, excess)
        # (b) any seed count, padded when it does not divide the device count: the same decisions and
        #     values equal to float32 rounding (XLA:CPU compiles another program for another batch shape)
        for seeds in map(int, sys.argv[2].split(",")):
            one, many = run(cfg, seeds, jax.devices()[:1]), run(cfg, seeds, jax.devices())
            for k in one:
                assert one[k].shape == many[k].shape == (seeds,) + one[k].shape[1:], k
                same(one[k], many[k], f"{name} {seeds} {k}")
    # (c) a group of two variants as one program (its episodes on one flat axis of seeds x variants),
    #     6 seeds padded to 8: the sharded group equals the one-device group
    from lapsrl_mjx import settings
    cfg = sw.variants["lapsrl_bimodal"]
    cfgs = {"a": cfg, "b": settings.update(cfg, alpha_per_n=4 * cfg.schedule.alpha_per_n)}
    def group(devices):
        return runner.run_group(bandit.EXPERIMENT, cfgs, seeds=6, base_seed=0, episodes=4, chunk=2,
                                ckpt_dirs={"a": None, "b": None}, devices=devices)
    one, many = group(jax.devices()[:1]), group(jax.devices())
    for v in cfgs:
        for k in one[v].metrics:
            same(one[v].metrics[k], many[v].metrics[k], f"group {v} {k}")
    print("SHARDING-EQUAL", ndev)
""")


# 4 devices: (a) 8 seeds, 2 a device; (b) 3 seeds, fewer than the devices, and 50, the sweeps' count: both
# padded (a count that divides is (a)'s). Each seed count is a program of its own on each side.
@pytest.mark.parametrize("ndev,seeds", [(4, "3,50")])
def test_sharded_equals_one_device(ndev, seeds):
    env = {
        **os.environ,
        "XLA_FLAGS": f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={ndev}",
        "JAX_PLATFORMS": "cpu",
    }
    proc = subprocess.run(
        [sys.executable, "-c", SHARD_SCRIPT, str(ndev), seeds],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"SHARDING-EQUAL {ndev}" in proc.stdout


def test_device_info_records_xla_flags_only_when_set(monkeypatch):
    from lapsrl_mjx import results

    monkeypatch.delenv("XLA_FLAGS", raising=False)
    assert "xla_flags" not in results.device_info()
    monkeypatch.setenv("XLA_FLAGS", "--xla_gpu_enable_command_buffer=+WHILE")
    assert results.device_info()["xla_flags"] == "--xla_gpu_enable_command_buffer=+WHILE"
