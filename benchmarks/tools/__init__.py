"""Tools that plan GPU sessions or read profiles: ``python3 -m benchmarks.tools.NAME --help`` (repo root).

* ``slice_plan``: the seed slices a sweep still needs, and those that fit a session's GPU time.
* ``sampler_time``: a Reacher LaPSRL sweep's GPU time from measured SARAH-LD step times.
* ``hlo_fusions``: what a profiled kernel runs (its HLO instruction, fused ops and source lines).
* ``profiling``: the kernels of one profiled call, from ``jax.profiler.trace``'s Chrome trace.
* ``bench``: one chunk's wall time against the number of vmapped seeds.
* ``bench_profile``: ``bench`` with each program's kernels.
"""
