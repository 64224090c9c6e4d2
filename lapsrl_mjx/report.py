"""``lapsrl-mjx report RESULTS_DIR``: figures (mean with standard-error bands per variant, PNG and PDF)
and a Markdown summary table, from the files ``lapsrl-mjx run`` wrote."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lapsrl_mjx import experiments, results


def _config(exp, values: dict):
    import dataclasses

    names = {f.name for f in dataclasses.fields(exp.config)}
    return exp.config(
        **{k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items() if k in names}
    )


def mean_se(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over seeds (axis 0) and its standard error (zero for a single seed)."""
    values = np.asarray(values, np.float64)
    mean = values.mean(0)
    if values.shape[0] < 2:
        return mean, np.zeros_like(mean)
    return mean, values.std(0, ddof=1) / np.sqrt(values.shape[0])


def make_report(results_dir: str | Path) -> list[Path]:
    """Draw the figure(s) and write ``summary.md``; returns the written paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results_dir = Path(results_dir)
    sweep, metrics, summaries = results.read(results_dir)
    if not metrics:
        raise FileNotFoundError(f"{results_dir} holds no finished variant (no metrics.npz)")
    exp = experiments.get(sweep["experiment"])
    per_variant = {}
    for name, m in metrics.items():
        cfg = _config(exp, sweep["variants"][name])
        per_variant[name] = (exp.panels(m, cfg), exp.summary(m, cfg))

    n_panels = len(next(iter(per_variant.values()))[0])
    fig, axes = plt.subplots(1, n_panels, figsize=(5.2 * n_panels, 3.9), squeeze=False)
    for i in range(n_panels):
        ax = axes[0, i]
        for name, (panels, _) in per_variant.items():
            p = panels[i]
            mean, se = mean_se(p.values)
            line = ax.plot(p.x, mean, label=name)[0]
            ax.fill_between(p.x, mean - se, mean + se, color=line.get_color(), alpha=0.25, linewidth=0)
        ax.set_title(p.title)
        ax.set_xlabel(p.xlabel)
        ax.set_ylabel(p.ylabel)
        ax.grid(alpha=0.3)
    seeds = next(iter(metrics.values()))[next(iter(next(iter(metrics.values()))))].shape[0]
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{sweep['name']}: mean over {seeds} seeds, bands = ±1 standard error", fontsize=10)
    fig.tight_layout()
    written = []
    for ext in ("png", "pdf"):
        path = results_dir / f"{sweep['name']}.{ext}"
        fig.savefig(path, dpi=150)
        written.append(path)
    plt.close(fig)

    cols = list(next(iter(per_variant.values()))[1])
    lines = [
        f"# {sweep['name']} ({sweep['experiment']})",
        "",
        f"{seeds} seeds, {sweep['episodes']} episodes. Device: {_device(summaries)}.",
        "",
        "| variant | " + " | ".join(cols) + " | wall time (s) |",
        "| --- | " + " | ".join("---" for _ in cols) + " | --- |",
    ]
    for name, (_, row) in per_variant.items():
        cells = [_fmt(row[c]) for c in cols]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {_wall(summaries[name])} |")
    md = results_dir / "summary.md"
    md.write_text("\n".join(lines) + "\n")
    written.append(md)
    return written


def _wall(summary: dict) -> str:
    """The variant's wall time; after a resume, that of the resumed part, and says so."""
    wall = f"{summary['wall_time_s']:.1f}"
    start = summary.get("resumed_from") or 0
    return wall if start == 0 else f"{wall} (resumed at episode {start})"


def _fmt(v: float) -> str:
    if isinstance(v, float) and (abs(v) >= 1e5 or (0 < abs(v) < 1e-3)):
        return f"{v:.3g}"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def _device(summaries: dict) -> str:
    d = next(iter(summaries.values()))["device"]
    return f"{d['device_count']} x {d['device_kind']} ({d['platform']})"
