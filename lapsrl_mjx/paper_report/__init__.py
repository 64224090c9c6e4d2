"""The paper's Fig. 1 from several sweeps' results (``lapsrl-mjx report DIR...``, :func:`make`): one figure
of three panels, the Pendulum's beyond the paper, and one ``REPORT.md``. The sweeps and their panels come
from ``sweeps/paper.toml`` (``plan.load_plan``); a sweep without results is listed as missing.
"""

from __future__ import annotations

import json
from pathlib import Path

from lapsrl_mjx.paper_report.data import (
    FIGURE,
    Sweep,
    episode_returns,
    find_sweeps,
    load_sweeps,
    mean_se,
    sliced,
    unfinished,
)
from lapsrl_mjx.paper_report.extras import (
    accuracy_section,
    gradient_section,
    settings_section,
    wall_times_section,
)
from lapsrl_mjx.paper_report.figure import draw_figure, draw_pendulum
from lapsrl_mjx.paper_report.machines import machines_section
from lapsrl_mjx.paper_report.panels import bandit_section, cartpole_section
from lapsrl_mjx.paper_report.reacher import agents_section, pendulum_section
from lapsrl_mjx.paper_report.stats import fit_exponent, gradient_bound, learning_test

__all__ = [
    "Sweep",
    "episode_returns",
    "find_sweeps",
    "fit_exponent",
    "gradient_bound",
    "learning_test",
    "machines_section",
    "make",
    "mean_se",
    "unfinished",
]


def seed_slices(dirs: list[Path], name: str) -> list[str]:
    """The seed slices of sweep ``name`` in ``dirs``, each with its episodes (``"icem.seeds_0_25 (100 of 100
    episodes)"``)."""
    from lapsrl_mjx import store

    out = []
    for f in sorted(
        {f for d in dirs for f, _ in store.slice_folders(d / name) if (f / store.SUMMARY).exists()}
    ):
        s = store.read_summary(f)
        out.append(f"{f.name} ({s.get('episodes_done', 0)} of {s.get('episodes', '?')} episodes)")
    return out


def make(dirs, out: str | Path, plan_path: str | Path | None = None) -> list[Path]:
    """Draw the figures and write ``REPORT.md`` in ``out`` from the sweeps in ``dirs``; returns the written
    paths."""
    from lapsrl_mjx.plan import load_plan
    from lapsrl_mjx.store import LEDGER

    dirs = [Path(d) for d in (dirs if isinstance(dirs, list | tuple) else [dirs])]
    plan = load_plan(plan_path)
    found = find_sweeps(dirs)
    sweeps = load_sweeps(plan, found, dirs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = draw_figure(sweeps, out)
    pendulum = draw_pendulum(sweeps, out)
    ledgers = [json.loads((d / LEDGER).read_text()) for d in dirs if (d / LEDGER).exists()]
    missing = [s.entry for s in sweeps if not s.metrics]
    lines = ["# Fig. 1 of the paper, reproduced", ""]
    lines += [f"![Fig. 1]({FIGURE}.png) ([PDF]({FIGURE}.pdf))", ""]
    if any(led.get("quick") for led in ledgers):
        lines += [
            "**Quick settings** (`reproduce --quick`): a check of the pipeline, not the paper's figure.",
            "",
        ]
    short = {s.entry.name: unfinished(s) for s in sweeps if s.metrics}
    in_slices = {s.entry.name: sliced(s) for s in sweeps if s.metrics}
    state = {n: "present, unfinished" if v or in_slices[n] else "present" for n, v in short.items()}
    lines += [
        "Sweeps: " + ", ".join(f"{s.entry.name} ({state.get(s.entry.name, 'MISSING')})" for s in sweeps),
        "",
    ]
    for e in missing:
        why = "no results in the given folders" if e.file.exists() else "its sweep file does not exist yet"
        if parts := seed_slices(dirs, e.name):
            why = "no variant has every seed yet; seed slices so far: " + ", ".join(parts)
            if e.panel == "reacher" and e.role == "agents":
                why += " (panel (c) shows the finished ones, their seeds in the label)"
        lines.append(f"- missing: **{e.name}** (`{e.file}`): {why}")
    for name, notes in short.items():
        if notes:
            lines.append(
                f"- unfinished: **{name}**: " + "; ".join(notes) + " (its tables and curves cover the "
                "episodes run; `lapsrl-mjx reproduce --resume` continues)"
            )
    for name, notes in in_slices.items():
        if notes:
            lines.append(
                f"- in seed slices: **{name}**: " + "; ".join(notes) + " (panel (c) and its tables show "
                "these seeds, named in the labels; `lapsrl-mjx run --seed-range A:B` runs the others)"
            )
    lines += ["", "## Panels", ""]
    claims: dict[str, list[str]] = {}
    sections = {"bandit": bandit_section, "cartpole": cartpole_section}
    for s in sweeps:
        if s.metrics and s.entry.panel in sections:
            sec, claims[s.entry.panel] = sections[s.entry.panel](s)
            lines += sec
    sec, claims["reacher"], reacher_claims = agents_section(sweeps, "reacher")
    lines += sec
    paper = {
        "bandit": "Both LaPSRL variants (Gaussian and bimodal priors) perform similarly to exact PSRL and "
        "follow the approximate shape of the theoretical O~(sqrt(T)) regret.",
        "cartpole": "All LaPSRL versions solve the task, even faster than the PSRL baseline; larger alpha "
        "converges more slowly.",
        "reacher": "LaPSRL learns very quickly; TD3 does not learn an equally good policy in a similar time; "
        "PPO is much less data efficient (shown after 7000 episodes).",
    }
    lines += ["## The paper's claims and ours", "", "| panel | the paper | ours |", "| --- | --- | --- |"]
    for p in ("bandit", "cartpole", "reacher"):
        ours = "<br>".join(claims.get(p) or ["not run (sweeps missing)"])
        lines.append(f"| {p} | {paper[p]} | {ours} |")
    lines += [""] + reacher_claims
    lines += pendulum_section(sweeps, bool(pendulum))
    lines += ["## Beyond the paper", ""]
    lines += gradient_section(sweeps) + accuracy_section(sweeps)
    lines += ["## Settings of every variant", ""]
    for s in sweeps:
        if s.sweep:
            lines += settings_section(s)
    lines += ["## Machine, versions and wall time", ""]
    lines += machines_section(sweeps)
    lines += wall_times_section(sweeps, ledgers)
    md = out / "REPORT.md"
    md.write_text("\n".join(lines) + "\n")
    return written + pendulum + [md]
