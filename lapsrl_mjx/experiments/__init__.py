"""Registry of the paper's experiments. Each module exports ``EXPERIMENT`` (an ``Experiment``)."""

from __future__ import annotations

import importlib

from lapsrl_mjx.experiments.base import Experiment

# name -> module path; imported lazily so that e.g. the bandit does not import MuJoCo.
_MODULES = {
    "bandit": "lapsrl_mjx.experiments.bandit",
    "cartpole": "lapsrl_mjx.experiments.cartpole",
    "pendulum": "lapsrl_mjx.experiments.pendulum",
    "pendulum_oracle": "lapsrl_mjx.experiments.pendulum_oracle",
    "pendulum_td3": "lapsrl_mjx.experiments.pendulum_td3",
    "reacher": "lapsrl_mjx.experiments.reacher",
    "reacher_oracle": "lapsrl_mjx.experiments.reacher_oracle",
    "reacher_ppo": "lapsrl_mjx.experiments.reacher_ppo",
    "reacher_td3": "lapsrl_mjx.experiments.reacher_td3",
}


def names() -> list[str]:
    return sorted(_MODULES)


def get(name: str) -> Experiment:
    """The experiment registered under ``name`` (``KeyError`` with the known names otherwise)."""
    if name not in _MODULES:
        raise KeyError(f"unknown experiment {name!r}; known: {', '.join(names())}")
    return importlib.import_module(_MODULES[name]).EXPERIMENT


def tiny(name: str) -> dict | None:
    """The ``TINY`` dict of ``Config`` overrides that experiment ``name``'s module defines (settings that
    run in seconds on a CPU: its contract test's), or ``None`` where the module has none."""
    get(name)
    return getattr(importlib.import_module(_MODULES[name]), "TINY", None)
