"""Beyond the paper: the bandit's regret exponent and the gradient-complexity bound of one sample."""

from __future__ import annotations

import warnings

import numpy as np


def fit_exponent(
    T: np.ndarray, cum_regret: np.ndarray, *, start_fraction: float = 0.1, boot: int = 1000, seed: int = 0
) -> dict[str, float]:
    """Fit ``log R(T) = a + b log T`` to the seed-mean cumulative regret ``[seeds, points]`` over
    ``T >= start_fraction * T_max`` (points of mean 0 left out); the 95% interval of ``b`` from ``boot``
    bootstrap resamples of the seeds.

    Returns:
        ``{"b", "lo", "hi", "a", "points"}``; ``b`` is ``nan`` with fewer than 3 usable points.
    """
    T = np.asarray(T, np.float64)
    R = np.asarray(cum_regret, np.float64)
    keep = T >= start_fraction * T.max()

    def slope(mean):
        ok = keep & (mean > 0)
        if ok.sum() < 3:
            return np.nan, np.nan, int(ok.sum())
        b, a = np.polyfit(np.log(T[ok]), np.log(mean[ok]), 1)
        return b, a, int(ok.sum())

    b, a, points = slope(R.mean(0))
    rng = np.random.default_rng(seed)
    s = R.shape[0]
    bs = np.array([slope(R[rng.integers(0, s, s)].mean(0))[0] for _ in range(boot if s > 1 else 0)])
    bs = bs[np.isfinite(bs)]
    lo, hi = np.percentile(bs, [2.5, 97.5]) if bs.size else (np.nan, np.nan)
    return {"b": float(b), "lo": float(lo), "hi": float(hi), "a": float(a), "points": points}


def gradient_bound(n: np.ndarray, schedule, d: int, episode: np.ndarray) -> np.ndarray:
    """The paper's gradient complexity of one SARAH-LD sample without constants and log factors:
    ``G(n) = (n + d sqrt(n) / eps) * n^2 L^2 / alpha^2`` with ``alpha = alpha_per_n * n`` and the
    ``schedule``'s ``L`` (``alpha / n`` for ``"alpha/n"``) and ``eps`` (Algorithm 2's for ``"algorithm2"``).
    """
    n = np.asarray(n, np.float64)
    alpha = schedule.alpha_per_n * n
    L = schedule.L
    L = alpha / np.maximum(n, 1.0) if isinstance(L, str) else np.full_like(n, float(L))
    eps = schedule.eps
    if isinstance(eps, str):
        eps = schedule.g / (np.asarray(episode, np.float64) * schedule.delta_max**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (n + d * np.sqrt(n) / eps) * (n * L / alpha) ** 2


def data_counts(experiment: str, metrics: dict, cfg) -> np.ndarray:
    """Data points the sample of each episode conditioned on, ``[seeds, episodes]``."""
    if "num_data" in metrics:
        return np.asarray(metrics["num_data"], np.float64)
    if experiment == "bandit":
        s, e = metrics["regret"].shape
        return np.broadcast_to(np.arange(e, dtype=np.float64) * cfg.pulls_per_episode, (s, e))
    raise KeyError("no 'num_data' metric")


LEARNS_FRACTION = 0.1
LEARNS_Z = 2.0
LEARNS_MIN_FALL = 0.5


def learning_test(values, *, fraction=LEARNS_FRACTION, z=LEARNS_Z, min_fall=LEARNS_MIN_FALL) -> dict:
    """Does a model's error fall from the first ``fraction`` of the episodes to the last? A one-sided,
    paired test over seeds: each seed's mean over its first and last ``k = max(1, episodes * fraction)``
    episodes, ``f_i`` and ``l_i``; it learns if ``mean(l - f) < -z * s.e.`` and the relative fall
    ``1 - mean(l) / mean(f)`` is at least ``min_fall`` (so that a drift significant only through many seeds
    does not count). Non-finite entries are left out.

    Args:
        values: ``[seeds, episodes]`` the error per episode (positive; its first episodes the prior's).
        fraction: the share of the episodes in the first and the last part.
        z: the standard errors the mean fall must exceed.
        min_fall: the least relative fall.

    Returns:
        ``{"learns", "first", "last", "fall", "z", "seeds", "k"}``: ``learns`` ``None`` where the test cannot
        be made (fewer than two seeds, fewer than ``2 k`` episodes, or a first part whose mean is not
        positive); ``first``/``last`` the means of ``f_i``/``l_i``; ``z`` negative for a fall.
    """
    v = np.asarray(values, np.float64)
    episodes = v.shape[1]
    k = max(1, int(episodes * fraction + 1e-9))
    with warnings.catch_warnings():  # a seed without a finite entry in a part: NaN, left out below
        warnings.simplefilter("ignore", RuntimeWarning)
        f, last = np.nanmean(v[:, :k], 1), np.nanmean(v[:, -k:], 1)
    ok = np.isfinite(last - f)
    n = int(ok.sum())
    f, last = f[ok], last[ok]
    d = last - f
    first_m, last_m = (float(f.mean()), float(last.mean())) if n else (np.nan, np.nan)
    mean_d = float(d.mean()) if n else np.nan
    se = float(d.std(ddof=1) / np.sqrt(n)) if n > 1 else np.nan
    if se > 0:
        zd = mean_d / se
    else:  # every seed fell (or rose) by the same amount, or no spread to judge by
        zd = float(np.sign(mean_d) * np.inf) if n > 1 and mean_d != 0 else np.nan
    fall = 1.0 - last_m / first_m if first_m > 0 else np.nan
    out = {"first": first_m, "last": last_m, "fall": float(fall), "z": float(zd), "seeds": n, "k": k}
    if n < 2 or episodes < 2 * k or not first_m > 0:
        return out | {"learns": None}
    return out | {"learns": bool(zd < -z and fall >= min_fall)}
