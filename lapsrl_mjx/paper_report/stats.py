"""Beyond the paper: the bandit's regret exponent and the gradient-complexity bound of one sample."""

from __future__ import annotations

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
