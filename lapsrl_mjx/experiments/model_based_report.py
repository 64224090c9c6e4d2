"""Panels and summary of a model-based LaPSRL experiment (``agents/model_based.py``: the Reacher's and the
Pendulum's): return, regret against the oracle's mean return, the model's one-step error and the sample's
training NLL, per episode (the same-state regret pairs two sweeps: ``reacher_oracle.regret_vs_oracle``)."""

from __future__ import annotations

import numpy as np

from lapsrl_mjx.experiments.base import Panel
from lapsrl_mjx.stats import summary_se


def panels(metrics: dict[str, np.ndarray], title: str, error: str, oracle: float) -> list[Panel]:
    """``error``: the model error's axis label (with its unit); ``oracle``: the oracle's mean return."""
    ret = metrics["return"].astype(np.float64)
    x = np.arange(ret.shape[1]) + 1
    model_error, nll = metrics["model_error"].astype(np.float64), metrics["train_nll"].astype(np.float64)
    return [
        Panel(f"{title}: episode return", "return", "episode", ret, x),
        Panel("Regret vs the oracle's mean return", f"{oracle:.3f} - return", "episode", oracle - ret, x),
        Panel("Model one-step error (this episode)", error, "episode", model_error, x),
        Panel("Sample's training NLL", "mean NLL per transition", "episode", nll, x),
    ]


def summary(metrics: dict[str, np.ndarray], error: str, oracle: float) -> dict[str, float]:
    ret = metrics["return"].astype(np.float64)
    last = ret[:, -max(1, ret.shape[1] // 10) :].mean(1)  # per seed, the last tenth of the episodes
    return {
        "return (all episodes)": float(ret.mean()),
        "s.e.": summary_se(ret.mean(1)),
        "return (last tenth)": float(last.mean()),
        "last-tenth s.e.": summary_se(last),
        "oracle mean return": oracle,
        "regret vs oracle mean (last tenth)": float(oracle - last.mean()),
        f"{error}, last episode": float(metrics["model_error"][:, -1].mean()),
        "step size (last episode)": float(metrics["step_size"][:, -1].mean()),
        "grad evals / episode": float(metrics["grad_evals"].mean()),
    }
