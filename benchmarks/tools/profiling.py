"""The kernels of one profiled call: ``jax.profiler.trace``'s Chrome trace, summed per kernel.

:func:`profile_call` runs a compiled, warmed-up call once under the profiler and reads the trace it
writes (``*.trace.json.gz``, Chrome's trace format). On a GPU the kernels are the events of the
device's stream threads; on the CPU (no device process) the XLA ops of the host's XLA threads. Per
call: wall time per step, the share of the call the traced kernels span (a trace whose event buffer
filled ends early), device-busy time per step (the union of the kernels' intervals: what is left of
the wall time is launch and host-sync latency), kernels per step and the largest kernels with their
launches and time per step. ``benchmarks/tools/bench_profile.py`` (a sweep's chunk) prints it, and so
do ``benchmarks/studies/kernel_profile.py`` (a SARAH-LD step) and ``reacher_speed.py --profile`` (an MJX
env step).
"""

from __future__ import annotations

import glob
import gzip
import json
import os
import time
from collections import defaultdict

import jax

# GPU: lines the profiler derives from the kernels (they would count each kernel twice)
_DERIVED = ("XLA Ops", "XLA Modules", "Steps", "Framework", "Source", "TensorFlow")
# CPU: executor spans, Python frames, control flow (its body's ops are events of their own) and the
# markers of an op's end
_HOST_WRAPPERS = ("ThunkExecutor", "Thunk::", "$", "while", "conditional", "call", "end: ")


_TRACE_FILES = ("*.trace.json.gz", "perfetto_trace.json.gz")


def _kernel_threads(events: list[dict]) -> tuple[set, str]:
    """The (pid, tid) pairs whose complete events are kernels, and which kind they are."""
    procs = {
        e["pid"]: e["args"]["name"] for e in events if e.get("ph") == "M" and e["name"] == "process_name"
    }
    threads = {
        (e["pid"], e["tid"]): e["args"]["name"]
        for e in events
        if e.get("ph") == "M" and e["name"] == "thread_name"
    }
    on_device = {k for k in threads if procs.get(k[0], "").startswith("/device:")}
    device = {k for k in on_device if "Stream" in threads[k]}  # the kernels, one thread per stream
    device = device or {k for k in on_device if not threads[k].startswith(_DERIVED)}
    if device:
        return device, "device"
    # XLA's CPU threads: its pool's, and the client's, which runs a small program's ops inline
    host = {k for k, name in threads.items() if name.startswith("tf_XLA")}
    return host, "host"


def _union_length(spans: list[tuple[float, float]]) -> float:
    total, end = 0.0, -float("inf")
    for a, b in sorted(spans):
        if b <= end:
            continue
        total += b - max(a, end)
        end = b
    return total


def summarise(trace: dict, steps: int, top: int = 10) -> dict:
    """Kernel time per step from a Chrome trace (``{"traceEvents": [...]}``, durations in us).

    Returns ``{"source", "kernels_per_step", "busy_us_per_step", "top": [{"name", "launches_per_step",
    "us_per_step", "share"}]}``; ``share`` is of the summed kernel time.
    """
    events = trace["traceEvents"]
    keep, source = _kernel_threads(events)
    count: dict[str, int] = defaultdict(int)
    dur: dict[str, float] = defaultdict(float)
    spans = []
    for e in events:
        if e.get("ph") != "X" or (e["pid"], e["tid"]) not in keep:
            continue
        if source == "host" and e["name"].startswith(_HOST_WRAPPERS):
            continue
        count[e["name"]] += 1
        dur[e["name"]] += float(e.get("dur", 0.0))
        spans.append((float(e["ts"]), float(e["ts"]) + float(e.get("dur", 0.0))))
    summed = sum(dur.values()) or 1.0
    order = sorted(dur, key=lambda k: -dur[k])[:top]
    rows = [
        {
            "name": k,
            "launches_per_step": count[k] / steps,
            "us_per_step": dur[k] / steps,
            "share": dur[k] / summed,
        }
        for k in order
    ]
    first = min((a for a, _ in spans), default=0.0)
    last = max((b for _, b in spans), default=0.0)
    return {
        "source": source,
        "span_us": last - first,
        "kernels_per_step": sum(count.values()) / steps,
        "busy_us_per_step": _union_length(spans) / steps,
        "top": rows,
    }


def trace_call(call, trace_dir: str) -> tuple[dict, float]:
    """Run ``call()`` (compiled and warmed up already) once under ``jax.profiler.trace``; return the
    Chrome trace it wrote and the call's wall time in seconds."""
    os.makedirs(trace_dir, exist_ok=True)

    def traces():  # the Chrome-format file, else the perfetto one (also Chrome's format)
        found = [glob.glob(os.path.join(trace_dir, "**", p), recursive=True) for p in _TRACE_FILES]
        return [set(f) for f in found]

    before = traces()
    with jax.profiler.trace(trace_dir, create_perfetto_trace=True):
        t0 = time.perf_counter()
        jax.block_until_ready(call())
        wall = time.perf_counter() - t0
    new = [sorted(now - old) for now, old in zip(traces(), before, strict=True)]
    new = new[0] or new[1]
    if not new:
        raise RuntimeError(f"jax.profiler.trace wrote no *.trace.json.gz under {trace_dir}")
    with gzip.open(new[-1]) as f:
        return json.load(f), wall


def profile_call(call, steps: int, trace_dir: str, top: int) -> dict:
    """:func:`summarise` of one traced ``call()`` of ``steps`` steps, with its wall time per step and the
    share of the call its kernels span (the profiler's event buffer is finite: a trace that ends early
    undercounts every kernel)."""
    trace, wall = trace_call(call, trace_dir)
    r = summarise(trace, steps, top)
    return {"wall_us_per_step": 1e6 * wall / steps, "covered": r["span_us"] / (1e6 * wall), **r}


def format_profile(r: dict, what: str) -> str:
    """The summary line and the top kernels of :func:`profile_call`'s result, as a markdown table."""
    lines = [
        "",
        f"{what}: {r['wall_us_per_step']:.1f} us/step wall, "
        f"{r['busy_us_per_step']:.1f} us/step {r['source']} busy, "
        f"{r['kernels_per_step']:.1f} kernels/step; the kernels span {r['covered']:.0%} of the call",
    ]
    if r["covered"] < 0.9:
        lines.append("  (the trace ends early, as its event buffer filled: fewer steps count every kernel)")
    lines += ["| kernel | launches / step | us / step | share of kernel time |", "| --- | --- | --- | --- |"]
    for k in r["top"]:
        name = k["name"] if len(k["name"]) <= 70 else k["name"][:67] + "..."
        cells = [name, f"{k['launches_per_step']:.2f}", f"{k['us_per_step']:.2f}", f"{k['share']:.1%}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
