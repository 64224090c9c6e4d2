"""The one estimator of every table and figure: the mean over seeds and its standard error.

Non-finite entries (a chain that diverged) are left out of both, never averaged in: the mean and
standard error at each point are over the seeds with a finite value there (NaN where none has one),
and :func:`count_masked` says how many entries were left out. The per-sweep report (``report.py``),
Fig. 1 and REPORT.md (``paper_report/``) and the tools (``tools/``) all use these.

The experiments' summary tables (``summary`` of each ``experiments/`` module) give one number per
sweep with :func:`summary_se`: every entry counts, and below two seeds the standard error is NaN (not
estimable). :func:`mean_se`'s zero below two seeds is a figure's band of no width.
"""

from __future__ import annotations

import numpy as np


def mean_se(values: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean over ``axis`` (the seeds) and its standard error (zero where fewer than two seeds count)."""
    values = np.moveaxis(np.asarray(values, np.float64), axis, 0)
    masked = np.where(np.isfinite(values), values, np.nan)
    count = np.isfinite(values).sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.nansum(masked, 0) / count
        dev = np.where(np.isfinite(masked), masked - mean, 0.0)
        var = (dev**2).sum(0) / (count - 1)
        se = np.where(count >= 2, np.sqrt(var / count), 0.0)
    mean = np.where(count > 0, mean, np.nan)
    return mean[()], se[()]  # over one axis of seeds: numpy scalars, not 0-d arrays


def summary_se(values: np.ndarray) -> float:
    """The standard error of the mean of ``values`` (one per seed; ``std(ddof=1) / sqrt(size)``), NaN
    with fewer than two."""
    values = np.asarray(values, np.float64).ravel()
    return float(values.std(ddof=1) / np.sqrt(values.size)) if values.size > 1 else float("nan")


def count_masked(values: np.ndarray) -> int:
    """Entries of ``values`` that :func:`mean_se` leaves out (non-finite)."""
    return int((~np.isfinite(np.asarray(values, np.float64))).sum())
