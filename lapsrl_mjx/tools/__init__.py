"""Tools over finished results: ``python -m lapsrl_mjx.tools.NAME --help`` for ``compare_runs`` (two runs,
metric by metric), ``run_times`` (chunk, compile and wall times) and ``episode_table`` (per-episode means)."""
