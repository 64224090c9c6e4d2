"""The Reacher LaPSRL experiment's panels and summary (``experiments/reacher.py``'s report): return,
regret against the oracle's mean return, the model's one-step error and the sample's training NLL, per
episode (the same-state regret pairs two sweeps: ``reacher_oracle.regret_vs_oracle``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from lapsrl_mjx.experiments.base import Panel
from lapsrl_mjx.stats import summary_se


def panels(metrics: dict[str, np.ndarray], cfg: Any) -> list[Panel]:
    ret = metrics["return"].astype(np.float64)
    x = np.arange(ret.shape[1]) + 1
    oracle = cfg.oracle_mean_return
    error, nll = metrics["model_error"].astype(np.float64), metrics["train_nll"].astype(np.float64)
    return [
        Panel("Reacher: episode return", "return", "episode", ret, x),
        Panel("Regret vs the oracle's mean return", f"{oracle:.3f} - return", "episode", oracle - ret, x),
        Panel("Model one-step error (this episode)", "fingertip error (m)", "episode", error, x),
        Panel("Sample's training NLL", "mean NLL per transition", "episode", nll, x),
    ]


def summary(metrics: dict[str, np.ndarray], cfg: Any) -> dict[str, float]:
    ret = metrics["return"].astype(np.float64)
    last = ret[:, -min(10, ret.shape[1]) :].mean(1)  # per seed
    return {
        "return (all episodes)": float(ret.mean()),
        "s.e.": summary_se(ret.mean(1)),
        "return (last 10 episodes)": float(last.mean()),
        "last-10 s.e.": summary_se(last),
        "oracle mean return": cfg.oracle_mean_return,
        "regret vs oracle mean (last 10)": float(cfg.oracle_mean_return - last.mean()),
        "model error, last episode (m)": float(metrics["model_error"][:, -1].mean()),
        "step size (last episode)": float(metrics["step_size"][:, -1].mean()),
        "grad evals / episode": float(metrics["grad_evals"].mean()),
    }
