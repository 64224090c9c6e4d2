"""The one estimator of every table and figure: the mean over seeds and its standard error.

:func:`mean_se` leaves non-finite entries (a diverged chain) out of both, never averaged in (NaN where no
seed is finite; :func:`count_masked` counts them). The experiments' summary rows use :func:`summary_se`,
where every entry counts and below two seeds the standard error is NaN (``mean_se``'s is a zero band).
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
