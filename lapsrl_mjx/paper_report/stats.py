"""Beyond the paper: the bandit's regret exponent and the gradient-complexity bound of one sample."""

from __future__ import annotations

import warnings

import numpy as np


def fit_exponent(
    T: np.ndarray, cum_regret: np.ndarray, *, start_fraction: float = 0.1, boot: int = 1000, seed: int = 0
) -> dict[str, float]:
    """Fit ``log R(T) = a + b log T`` to the seed-mean cumulative regret, ``T >= start_fraction * T_max``.

    The confidence interval is the 2.5-97.5 percentile of ``b`` over a bootstrap over seeds (resample the
    seeds, average, refit). Points where the mean regret is 0 are left out of the fit.

    Args:
        T: ``[points]`` horizon (pulls) at each point.
        cum_regret: ``[seeds, points]`` cumulative regret.
        start_fraction: the fit uses ``T >= start_fraction * max(T)`` (the early transient left out).
        boot: bootstrap resamples.
        seed: bootstrap RNG seed.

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
    """The paper's gradient complexity of one SARAH-LD sample (Theorem "Corollary 2.1 of Kinoshita and
    Suzuki" in the appendix, which its Corollary ``corr:sample_complexity`` instantiates with gamma = n),
    without the constants and log factors its O-tilde hides::

        G(n) = (n + d sqrt(n) / eps) * gamma^2 L^2 / alpha^2,   gamma = n, alpha = alpha_per_n * n

    with the variant's ``schedule`` (``samplers/schedule.Schedule``): its ``L`` (``alpha / n`` for
    ``"alpha/n"``, so that the last factor is 1) and ``eps`` (Algorithm 2's ``g / (l Delta_max^2)`` for
    ``"algorithm2"``).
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


LEARNS_FRACTION = 0.1  # the first and the last tenth of the episodes
LEARNS_Z = 2.0  # the paired fall must exceed this many standard errors
LEARNS_MIN_FALL = 0.5  # and be at least this share of the first tenth's mean


def learning_test(
    values: np.ndarray,
    *,
    fraction: float = LEARNS_FRACTION,
    z: float = LEARNS_Z,
    min_fall: float = LEARNS_MIN_FALL,
) -> dict:
    """Does a model's error fall from the first ``fraction`` of the episodes to the last? A one-sided,
    paired test over seeds with a floor on the size of the fall.

    Each seed's mean over its first ``k = max(1, episodes * fraction)`` episodes, ``f_i``, and over its
    last ``k``, ``l_i``; their paired differences ``d_i = l_i - f_i``. The model learns if both

    * the mean difference is below zero by more than ``z`` standard errors of the mean over seeds
      (``mean(d) < -z * s.e.(d)``): a fall that the spread over seeds does not explain (one-sided, as only
      a fall counts; pairing removes what differs between seeds but not between episodes), and
    * the fall is at least ``min_fall`` of the first tenth's level (``1 - mean(l) / mean(f) >= min_fall``),
      so that a drift the test finds significant only because there are many seeds (the record's 50)
      does not count: a model that learns the dynamics cuts its error several-fold within the run (the
      Reacher record's two variants that learn cut their one-step error by 94% and 98% over 100
      episodes), while one that stays at its prior draw moves by a few per cent either way (its
      paper-literal variants by +0.5% and +1.5%, their tip distance by -4% at -1.5 s.e.). Half lies far
      from both, so the verdict does not hang on the threshold.

    It is meant for a positive error whose first episodes are the prior's (the Reacher's ``model_error``,
    the one-step fingertip error of each episode's sample on that episode's own transitions, which it was
    not conditioned on). Non-finite entries are left out (``lapsrl_mjx.stats.mean_se``).

    Args:
        values: ``[seeds, episodes]`` the error per episode.
        fraction: the share of the episodes in the first and the last part.
        z: the standard errors the mean fall must exceed.
        min_fall: the least relative fall.

    Returns:
        ``{"learns", "first", "last", "fall", "z", "seeds", "k"}``: ``learns`` ``True``/``False``, or
        ``None`` where the test cannot be made (fewer than two seeds with finite differences, fewer than
        ``2 k`` episodes so that the two parts overlap, or a first part whose mean is not positive);
        ``first`` and ``last`` the means over seeds of ``f_i`` and ``l_i``; ``fall`` the relative fall
        ``1 - last / first``; ``z`` the mean difference in standard errors (negative: a fall).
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
