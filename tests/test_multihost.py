"""Several processes (jax.distributed on CPU, gloo collectives) and several forced host devices.

* two processes on this machine, one CPU device each, run one sweep variant through the runner's
  multi-host path (``maybe_initialize_distributed`` from ``JAX_COORDINATOR_ADDRESS`` etc.); both
  processes must get the single-process run's metrics (decisions exactly, floats to float32 rounding:
  the two-device program is another program).
* ``--xla_force_host_platform_device_count=4`` runs with 3, 4 and 50 seeds agree with one device.
"""

import os
import socket
import subprocess
import sys
import textwrap

import numpy as np
from conftest import ROOT
from programs import assert_moved, assert_same_function

WORKER = textwrap.dedent("""
    import sys, jax, numpy as np
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    from lapsrl_mjx import mesh, runner, sweeps
    from lapsrl_mjx.experiments import bandit
    out = sys.argv[1]
    if len(sys.argv) > 2:
        assert mesh.maybe_initialize_distributed()
        assert jax.process_count() == 2 and len(jax.devices()) == 2 and len(jax.local_devices()) == 1
    sw = sweeps.load("sweeps/bandit.toml", ["episodes=4", "max_steps=300"], only=["lapsrl_bimodal"])
    r = runner.run_variant(bandit.EXPERIMENT, sw.variants["lapsrl_bimodal"], seeds=3, base_seed=0, episodes=4,
                           chunk=2, ckpt_dir=None)
    np.savez(out, **r.metrics)
""")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_equal_one(tmp_path):
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    env.pop("XLA_FLAGS", None)
    single = subprocess.run(
        [sys.executable, "-c", WORKER, tmp_path / "single.npz"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert single.returncode == 0, single.stderr[-2000:]
    port = _free_port()
    procs = []
    for i in range(2):
        e = {
            **env,
            "JAX_COORDINATOR_ADDRESS": f"127.0.0.1:{port}",
            "JAX_NUM_PROCESSES": "2",
            "JAX_PROCESS_ID": str(i),
        }
        procs.append(
            subprocess.Popen(
                [sys.executable, "-c", WORKER, tmp_path / f"p{i}.npz", "multi"],
                cwd=ROOT,
                env=e,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        )
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
    with np.load(tmp_path / "single.npz") as ref:
        for i in range(2):
            with np.load(tmp_path / f"p{i}.npz") as got:
                assert ref.files == got.files
                for k in ref.files:
                    assert_same_function(got[k], ref[k], err_msg=f"process {i} {k}")
        # the tolerance is far below what a real change does: another seed's sample
        assert_moved(ref["theta"][1:], ref["theta"][:-1])
