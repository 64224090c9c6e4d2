"""Tools over finished results: ``python -m lapsrl_mjx.tools.NAME --help`` for ``run_times`` (chunk, compile
and wall times) and ``episode_table`` (per-episode means)."""
