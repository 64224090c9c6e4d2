"""Tools over finished results (no experiment runs): ``python -m lapsrl_mjx.tools.NAME --help``.

* ``compare_runs``: two runs of one sweep, metric by metric (e.g. a CPU and a GPU run).
* ``run_times``: the chunk, compile and wall times of runs from their ``summary.json`` files.
* ``episode_table``: per-episode means and standard errors of a run's metrics, or of the paired
  difference of two runs over the same seeds.
"""
