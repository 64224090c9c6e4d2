"""Results on disk: per variant ``metrics.npz`` ([seeds, episodes, ...] arrays) and ``summary.json``.

Layout::

    results/<sweep>/sweep.json                 # the sweep, resolved (every variant's full config)
    results/<sweep>/<variant>/metrics.npz      # numpy arrays, portable
    results/<sweep>/<variant>/summary.json     # config, versions, device, wall time, gradient evals
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

from lapsrl_mjx import settings

PACKAGES = (
    "lapsrl_mjx",
    "jax",
    "jaxlib",
    "numpy",
    "mujoco",
    "mujoco-mjx",
    "brax",
    "optax",
    "orbax-checkpoint",
)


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
        # compiler flags change speed (command buffers) and may change rounding: a run records them
        **({"xla_flags": os.environ["XLA_FLAGS"]} if os.environ.get("XLA_FLAGS") else {}),
    }


def write_variant(directory: Path, metrics: dict[str, np.ndarray], summary: dict[str, Any]) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(directory / "metrics.npz", **metrics)
    (directory / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default) + "\n")


def episodes_done(summary: dict) -> int:
    """The episodes a variant's ``summary.json`` holds: ``episodes_done`` (fewer than ``episodes`` where a
    time limit stopped the run), or all of them for a summary from before that field existed."""
    return int(summary.get("episodes_done", summary["episodes"]))


def calls(summary: dict) -> list[dict]:
    """The calls that ran a run (``summary.json``'s ``calls``: episodes from-to, machine, wall and compile
    time) where they cover it from episode 0; none for a run resumed from a checkpoint written before
    calls were kept, or from before the field existed."""
    kept = summary.get("calls") or []
    return kept if kept and kept[0]["from"] == 0 else []


def _json_default(o):
    if dataclasses.is_dataclass(o):
        return dataclasses.asdict(o)
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2, default=_json_default) + "\n")


def read(results_dir: Path) -> tuple[dict, dict[str, dict[str, np.ndarray]], dict[str, dict]]:
    """Read a sweep's results: ``(sweep_json, {variant: metrics}, {variant: summary})``."""
    results_dir = Path(results_dir)
    sweep_file = results_dir / "sweep.json"
    if not sweep_file.exists():
        raise FileNotFoundError(
            f"{results_dir} holds no sweep.json: is it a results folder of 'lapsrl-mjx run'?"
        )
    sweep = json.loads(sweep_file.read_text())
    metrics, summaries = {}, {}
    for name in sweep["variants"]:
        d = results_dir / name
        if (d / "metrics.npz").exists():
            with np.load(d / "metrics.npz") as z:
                metrics[name] = {k: z[k] for k in z.files}
            summaries[name] = json.loads((d / "summary.json").read_text())
    return sweep, metrics, summaries


def variant_config(exp, values: dict):
    """The experiment's ``Config`` from a variant's settings in ``sweep.json`` or ``summary.json``
    (nested or, from older versions, flat; unknown keys left out: ``settings.build``)."""
    return settings.build(exp.config, values, lenient=True)
