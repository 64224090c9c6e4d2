"""``lapsrl-mjx report RESULTS_DIR``: figures (mean with standard-error bands per variant, PNG and PDF)
and a Markdown summary table, from the files ``lapsrl-mjx run`` wrote."""

from __future__ import annotations

from pathlib import Path

from lapsrl_mjx import experiments, results, store
from lapsrl_mjx.results import nonfinite_samples
from lapsrl_mjx.stats import count_masked, mean_se  # noqa: F401  (mean_se: also this module's API)


def make_report(results_dir: str | Path) -> list[Path]:
    """Draw the figure(s) and write ``summary.md``; returns the written paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results_dir = Path(results_dir)
    sweep, metrics, summaries = store.read(results_dir)
    if not metrics:
        raise FileNotFoundError(f"{results_dir} holds no finished variant (no metrics.npz)")
    exp = experiments.get(sweep["experiment"])
    per_variant = {}
    for name, m in metrics.items():
        cfg = results.variant_config(exp, sweep["variants"][name])
        per_variant[name] = (exp.panels(m, cfg), exp.summary(m, cfg))

    masked_notes: list[str] = []
    n_panels = len(next(iter(per_variant.values()))[0])
    fig, axes = plt.subplots(1, n_panels, figsize=(5.2 * n_panels, 3.9), squeeze=False)
    for i in range(n_panels):
        ax = axes[0, i]
        for name, (panels, _) in per_variant.items():
            p = panels[i]
            mean, se = mean_se(p.values)
            if count_masked(p.values):
                masked_notes.append(f"{name}, panel '{p.title}': {count_masked(p.values)} non-finite values")
            line = ax.plot(p.x, mean, label=name)[0]
            ax.fill_between(p.x, mean - se, mean + se, color=line.get_color(), alpha=0.25, linewidth=0)
        ax.set(title=p.title, xlabel=p.xlabel, ylabel=p.ylabel)
        ax.grid(alpha=0.3)
    seeds = next(iter(metrics.values()))[next(iter(next(iter(metrics.values()))))].shape[0]
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{sweep['name']}: mean over {seeds} seeds, bands = ±1 standard error", fontsize=10)
    fig.tight_layout()
    written = save_figure(fig, results_dir / sweep["name"])

    cols = list(next(iter(per_variant.values()))[1])
    nonfinite = {name: nonfinite_samples(m) for name, m in metrics.items()}
    extra = ["non-finite samples"] if any(v is not None for v in nonfinite.values()) else []
    lines = [
        f"# {sweep['name']} ({sweep['experiment']})",
        "",
        f"{seeds} seeds, {sweep['episodes']} episodes{_stopped(summaries, sweep['episodes'])}. "
        f"Device: {_device(summaries)}.",
        "",
        "| variant | " + " | ".join(cols + extra) + " | wall time (s) |",
        "| --- | " + " | ".join("---" for _ in cols + extra) + " | --- |",
    ]
    for name, (_, row) in per_variant.items():
        cells = [_fmt(row[c]) for c in cols]
        if extra:
            cells.append("n/a" if nonfinite[name] is None else str(nonfinite[name]))
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {_wall(summaries[name])} |")
    if extra:
        lines += ["", "non-finite samples: seed-episodes whose posterior sample was NaN or inf."]
    if masked_notes:
        lines += ["", "Left out of the curves' means (non-finite): " + "; ".join(masked_notes) + "."]
    md = results_dir / "summary.md"
    md.write_text("\n".join(lines) + "\n")
    written.append(md)
    return written


def _stopped(summaries: dict, episodes: int) -> str:
    """``" (stopped early: V after N of E)"`` for the variants a time limit stopped, else ``""``."""
    done = {n: store.episodes_done({"episodes": episodes, **s}) for n, s in summaries.items()}
    short = {n: d for n, d in done.items() if d < episodes}
    if not short:
        return ""
    return " (stopped early: " + ", ".join(f"{n} after {d} of {episodes}" for n, d in short.items()) + ")"


def _wall(summary: dict) -> str:
    """The variant's wall time; after a resume, that of the resumed part, and says so, with the sum of
    every chunk's time over all the calls (compiling left out) when the summary lists them."""
    wall = f"{summary['wall_time_s']:.1f}"
    start = summary.get("resumed_from") or 0
    if start == 0:
        return wall
    chunks = summary.get("chunk_times_s")
    total = f"; chunks {sum(chunks):.1f} s in all" if chunks else ""
    return f"{wall} (resumed at episode {start}{total})"


def _fmt(v: float) -> str:
    if isinstance(v, float) and (abs(v) >= 1e5 or (0 < abs(v) < 1e-3)):
        return f"{v:.3g}"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def _device(summaries: dict) -> str:
    d = next(iter(summaries.values()))["device"]
    return f"{d['device_count']} x {d['device_kind']} ({d['platform']})"


def save_figure(fig, stem: Path) -> list[Path]:
    """Write ``fig`` as ``stem.png`` and ``stem.pdf`` (150 dpi), close it, return the two paths."""
    import matplotlib.pyplot as plt

    written = []
    for ext in ("png", "pdf"):
        path = stem.with_name(f"{stem.name}.{ext}")
        fig.savefig(path, dpi=150)
        written.append(path)
    plt.close(fig)
    return written
