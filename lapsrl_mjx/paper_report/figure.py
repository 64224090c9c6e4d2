"""The three-panel figure (``paper_fig1.png`` / ``.pdf``) and, beyond the paper, the Pendulum's
(``pendulum.png`` / ``.pdf``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lapsrl_mjx.paper_report.data import (
    FIGURE,
    Sweep,
    agent_returns,
    log_binned,
    mean_se,
    oracle_level,
    panel_curves,
)
from lapsrl_mjx.plan import PAPER_PANELS


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _seeds(sweeps: list[Sweep]) -> str:
    return "/".join(map(str, sorted({s.sweep["seeds"] for s in sweeps if s.sweep}))) or "?"


def agents_axes(ax, sweeps: list[Sweep], panel: str, regret: bool) -> None:
    """The ``panel`` agents' return (``regret``: oracle level minus it) per episode on ``ax``, a log axis,
    with the oracle's and the random policy's levels."""
    oracle, agents = oracle_level(sweeps, panel), agent_returns(sweeps, panel)
    y_of = (lambda v: oracle[0] - v) if oracle and regret else (lambda v: v)  # noqa: E731
    cycle = _pyplot().rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (label, r) in enumerate(agents.items()):
        color = cycle[i % len(cycle)]
        x, y = log_binned(y_of(r))
        mean, se = mean_se(y)
        ax.plot(x, mean, color=color, label=f"{label} ({r.shape[1]} episodes)")
        ax.fill_between(x, mean - se, mean + se, color=color, alpha=0.25, linewidth=0)
    if oracle is not None:
        at = y_of(oracle[0])
        ax.axhspan(at - oracle[1], at + oracle[1], color="k", alpha=0.15, linewidth=0)
        ax.axhline(at, color="k", lw=1, label=f"iCEM oracle (return {oracle[0]:.2f})")
        if np.isfinite(oracle[2]):
            ax.axhline(y_of(oracle[2]), color="gray", ls="--", lw=1, label="random policy")
    regrets = oracle is not None and regret
    ax.set_ylabel("average regret per episode (oracle - return)" if regrets else "episode return")
    missing = [
        s.entry.name + (" (seed slices only)" if s.partial else "")
        for s in sweeps
        if s.entry.panel == panel and not s.metrics
    ]
    note = "missing: " + ", ".join(missing) if missing else None
    ax.set_xscale("log")
    ax.set_xlabel("episode (log scale)")
    if ax.get_legend_handles_labels()[0]:  # below the panel (inside, it hides curves); the note as its title
        ax.legend(
            fontsize=7, title=note, title_fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2
        )
    elif note:
        ax.text(0.5, 0.5, note, transform=ax.transAxes, fontsize=8, color="gray", ha="center", va="center")


def draw_figure(sweeps: list[Sweep], folder: Path) -> list[Path]:
    """Draw the three panels into ``folder/paper_fig1.png`` and ``.pdf``; returns the written paths."""
    sweeps = [s for s in sweeps if s.entry.panel in PAPER_PANELS]
    fig, axes = _pyplot().subplots(1, 3, figsize=(15.5, 5.4))
    titles = {"bandit": "(a) Gaussian bandit", "cartpole": "(b) Cartpole", "reacher": "(c) Reacher"}
    for ax, panel in zip(axes[:2], ("bandit", "cartpole"), strict=True):
        present = [s for s in sweeps if s.entry.panel == panel and s.metrics]
        ax.set_title(titles[panel])
        if not present:
            note = f"no results ({panel} sweep missing)"
            ax.text(0.5, 0.5, note, ha="center", va="center", transform=ax.transAxes)
            continue
        for s in present:
            curves = panel_curves(s)
            for name, (x, v, _, _) in curves.items():
                mean, se = mean_se(v)
                line = ax.plot(x, mean, label=name)[0]
                ax.fill_between(x, mean - se, mean + se, color=line.get_color(), alpha=0.25, linewidth=0)
        ax.set_xlabel(next(iter(curves.values()))[2])
        ax.set_ylabel(next(iter(curves.values()))[3])
        ax.legend(fontsize=7)
    axes[2].set_title(titles["reacher"])
    agents_axes(axes[2], sweeps, "reacher", regret=True)
    for a in axes:
        a.grid(alpha=0.3)
    sliced = "; a seed slice's curve: over its seeds" if any(s.partial for s in sweeps) else ""
    fig.suptitle(
        f"Fig. 1 reproduced: mean over {_seeds(sweeps)} seeds{sliced}, bands = ±1 standard error", fontsize=10
    )
    fig.tight_layout()
    from lapsrl_mjx import report

    return report.save_figure(fig, folder / FIGURE)


def draw_pendulum(sweeps: list[Sweep], folder: Path) -> list[Path]:
    """The Pendulum agents' returns into ``folder/pendulum.png`` and ``.pdf``; the written paths (or none)."""
    sweeps = [s for s in sweeps if s.entry.panel == "pendulum"]
    if not any(s.metrics for s in sweeps):
        return []
    fig, ax = _pyplot().subplots(figsize=(7.5, 5.8))
    ax.set_title(f"Pendulum-v1 swing-up (beyond the paper): mean over {_seeds(sweeps)} seeds, ±1 s.e.")
    agents_axes(ax, sweeps, "pendulum", regret=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    from lapsrl_mjx import report

    return report.save_figure(fig, folder / "pendulum")
