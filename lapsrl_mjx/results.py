"""What a run's ``summary.json`` records beside its identity and timings (the package versions, the machine,
the metrics' totals) and reading its calls and config back; the files' layout is :mod:`lapsrl_mjx.store`'s."""

from __future__ import annotations

import importlib.metadata
import os
import platform
from typing import Any

import numpy as np

from lapsrl_mjx import settings

PACKAGES = ("lapsrl_mjx", "jax", "jaxlib", "numpy", "mujoco", "mujoco-mjx", "optax", "orbax-checkpoint")


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            out[p] = "not installed"
    if out["lapsrl_mjx"] == "not installed":  # run from a source tree on the path (no pip install)
        from lapsrl_mjx import __version__

        out["lapsrl_mjx"] = f"{__version__} (source tree)"
    return out


def device_info() -> dict[str, Any]:
    import jax  # here, so that reading results (tools, reports) does not start jax

    devs = jax.devices()
    return {
        "platform": devs[0].platform,
        "device_kind": devs[0].device_kind,
        "device_count": len(devs),
        "process_count": jax.process_count(),
        "host": platform.node(),
        "cpu": platform.processor() or platform.machine(),
        # compiler flags change speed and may change rounding
        **({"xla_flags": os.environ["XLA_FLAGS"]} if os.environ.get("XLA_FLAGS") else {}),
    }


def calls(summary: dict) -> list[dict]:
    """The calls that ran a run (``summary.json``'s ``calls``: episodes from-to, machine, wall and compile
    time) where they cover it from episode 0, else none."""
    kept = summary.get("calls") or []
    return kept if kept and kept[0]["from"] == 0 else []


def nonfinite_samples(metrics: dict[str, np.ndarray]) -> int | None:
    """Seed-episodes whose posterior sample was non-finite (the ``nonfinite`` metric, ``[seeds, episodes]``);
    ``None`` where the experiment has no such metric."""
    flag = metrics.get("nonfinite")
    return None if flag is None else int(np.asarray(flag).astype(bool).sum())


def metrics_record(exp, metrics: dict[str, np.ndarray], cfg) -> dict[str, Any]:
    """A ``summary.json``'s record of the metrics: gradient evaluations (in all, per seed-episode), the
    non-finite posterior samples and the experiment's summary row."""
    ge = metrics.get("grad_evals")
    return {
        "grad_evals_total": None if ge is None else int(ge.astype("int64").sum()),
        "grad_evals_per_seed_episode": None if ge is None else float(ge.mean()),
        "nonfinite_samples": nonfinite_samples(metrics),
        "summary": exp.summary(metrics, cfg),
    }


def variant_config(exp, values: dict):
    """The experiment's ``Config`` from a variant's settings in ``sweep.json`` or ``summary.json`` (nested or
    flat; unknown keys left out)."""
    return settings.build(exp.config, values, lenient=True)
