"""benchmarks/studies/kernel_profile.py: kernel time per step from a Chrome trace, against hand-computed
values, and one profiled call on the CPU end to end."""

import importlib.util
import json
import sys

import pytest
from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks" / "studies"))
_spec = importlib.util.spec_from_file_location(
    "kernel_profile", ROOT / "benchmarks" / "studies" / "kernel_profile.py"
)
kernel_profile = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(kernel_profile)


def _meta(kind, pid, tid, name):
    return {"ph": "M", "name": kind, "pid": pid, "tid": tid, "args": {"name": name}}


def _x(pid, tid, name, ts, dur):
    return {"ph": "X", "pid": pid, "tid": tid, "name": name, "ts": ts, "dur": dur}


def test_device_streams_only_and_busy_union():
    events = [
        _meta("process_name", 1, 0, "/device:GPU:0"),
        _meta("thread_name", 1, 7, "Stream #7(Compute)"),
        _meta("thread_name", 1, 8, "XLA Ops"),
        _meta("process_name", 2, 0, "/host:CPU"),
        _meta("thread_name", 2, 3, "python3"),
        _x(1, 7, "gemm_a", 0, 10),
        _x(1, 7, "fusion_b", 5, 10),  # overlaps gemm_a by 5 us: busy time counts it once
        _x(1, 7, "gemm_a", 20, 10),
        _x(1, 8, "gemm_a", 0, 40),  # a derived line of the same device: not a kernel
        _x(2, 3, "$python frame", 0, 100),
    ]
    r = kernel_profile.summarise({"traceEvents": events}, steps=2)
    assert r["source"] == "device"
    assert r["kernels_per_step"] == pytest.approx(1.5)
    assert r["busy_us_per_step"] == pytest.approx((15 + 10) / 2)
    top = {k["name"]: k for k in r["top"]}
    assert set(top) == {"gemm_a", "fusion_b"}
    assert top["gemm_a"]["launches_per_step"] == pytest.approx(1.0)
    assert top["gemm_a"]["us_per_step"] == pytest.approx(10.0)
    assert top["gemm_a"]["share"] == pytest.approx(20 / 30)
    assert r["top"][0]["name"] == "gemm_a"  # by time
    assert len(kernel_profile.summarise({"traceEvents": events}, steps=2, top=1)["top"]) == 1


def test_cpu_trace_counts_xla_ops_not_wrappers():
    events = [
        _meta("process_name", 5, 0, "/host:CPU"),
        _meta("thread_name", 5, 1, "tf_XLAEigen/123"),
        _meta("thread_name", 5, 2, "tf_XLAPjRtCpuClient/9"),
        _x(5, 1, "ThunkExecutor::Execute", 0, 50),
        _x(5, 1, "while.3", 0, 40),
        _x(5, 1, "dot.1", 0, 4),
        _x(5, 1, "add_fusion.2", 10, 6),
        _x(5, 2, "ThunkExecutor::Execute (wait for completion)", 0, 60),
    ]
    r = kernel_profile.summarise({"traceEvents": events}, steps=1)
    assert r["source"] == "host"
    assert {k["name"] for k in r["top"]} == {"dot.1", "add_fusion.2"}
    assert r["busy_us_per_step"] == pytest.approx(10.0)


def test_cpu_ops_run_inline_on_the_client_thread_count():
    # a small program's ops run on the client's own thread, each followed by an "end: " marker
    events = [
        _meta("process_name", 5, 0, "/host:CPU"),
        _meta("thread_name", 5, 2, "tf_XLAPjRtCpuClient/9"),
        _meta("thread_name", 5, 3, "python3"),
        _x(5, 2, "ThunkExecutor::Execute", 0, 30),
        _x(5, 2, "dot.1", 0, 4),
        _x(5, 2, "end: dot.1", 4, 0),
        _x(5, 2, "add_fusion.2", 5, 2),
        _x(5, 2, "dot.1", 10, 4),
        _x(5, 3, "$python frame", 0, 30),
    ]
    r = kernel_profile.summarise({"traceEvents": events}, steps=2)
    assert r["source"] == "host"
    assert {k["name"]: k["launches_per_step"] for k in r["top"]} == {"dot.1": 1.0, "add_fusion.2": 0.5}
    assert r["busy_us_per_step"] == pytest.approx(5.0)


def test_profiles_one_call_on_the_cpu(tmp_path, capsys):
    out = tmp_path / "k.json"
    kernel_profile.main(
        [
            "--chains",
            "1",
            "--n",
            "50",
            "--steps",
            "20",
            "--top",
            "3",
            "--grad",
            "autodiff",
            "manual",
            "--trace-dir",
            str(tmp_path / "t"),
            "--out",
            str(out),
        ]
    )
    rows = json.loads(out.read_text())["rows"]
    assert [r["grad"] for r in rows] == ["autodiff", "manual"]
    for r in rows:
        assert r["chains"] == 1 and r["n"] == 50
        assert r["source"] == "host" and len(r["top"]) == 3
        assert 0 < r["busy_us_per_step"] and r["kernels_per_step"] > 1
    assert capsys.readouterr().out.count("kernels/step") == 2


def test_device_without_stream_threads_skips_derived_lines():
    events = [
        _meta("process_name", 1, 0, "/device:GPU:0"),
        _meta("thread_name", 1, 4, "compute 0"),
        _meta("thread_name", 1, 5, "XLA Ops"),
        _x(1, 4, "gemm", 0, 8),
        _x(1, 5, "dot.1", 0, 8),
    ]
    r = kernel_profile.summarise({"traceEvents": events}, steps=1)
    assert r["source"] == "device" and [k["name"] for k in r["top"]] == ["gemm"]


def test_names_what_the_top_kernels_run_with_the_sweep_s_step(tmp_path, capsys):
    # --hlo: each top kernel's HLO instruction, its fused ops and their source lines, for the step the
    # Reacher sweep takes (the difference in one pass, block draws, one buffer per chain)
    out = tmp_path / "k.json"
    argv = ["--chains", "2", "--n", "50", "--steps", "8", "--unroll", "2", "--top", "4"]
    argv += ["--grad", "manual_difference", "--draws", "block", "--per-chain", "--hlo"]
    kernel_profile.main([*argv, "--trace-dir", str(tmp_path / "t"), "--out", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    assert row["grad"] == "manual_difference" and row["draws"] == "block" and row["per_chain"]
    found = [k["hlo"] for k in row["top"] if k["hlo"] is not None]
    assert found, row["top"]  # the CPU's op names are the HLO instructions' own
    assert all(h["ops"] and h["hlo"] for h in found)
    sources = [s for h in found for s in h["sources"]]
    assert any(s.split(":")[0] in ("sarah_ld.py", "mlp_grad.py", "sarah_epochs.py") for s in sources), sources
    assert "what it runs" in capsys.readouterr().out
