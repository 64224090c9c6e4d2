"""The paper's Fig. 1 from several sweeps' results: one figure of three panels and one ``REPORT.md``.

``lapsrl-mjx report DIR...`` (several sweep folders, or the folder of ``lapsrl-mjx reproduce``) calls
:func:`make`. The sweeps and their panels come from ``sweeps/paper.toml`` (``plan.load_plan``):

* (a) bandit: cumulative expected regret against pulls, every variant of the ``bandit`` sweep;
* (b) Cartpole: the fraction of runs that have solved the task by each episode;
* (c) Reacher: average regret per episode, ``oracle level - return``, for every variant of the
  ``agents`` sweeps (LaPSRL, TD3, PPO), with the iCEM oracle's level (``role = "oracle"``) at 0 and the
  random policy's level; without an oracle the panel shows returns.

Curves are the mean over seeds with a band of one standard error. A sweep of the plan that has no results
is listed as missing in the report and in its panel; nothing fails.

Contract for the Reacher agents' results (LaPSRL, TD3, PPO): their experiment's per-episode view
(``Experiment.per_episode``, ``experiments/base.py``) holds ``return``, the undiscounted return of every
finished episode, as ``[seeds, episodes]`` (:func:`episode_returns`); TD3 and PPO, whose runner unit is a
training iteration, derive it from their iterations' ``episode_return`` and ``episode_done``.

The paper's claims beside ours (``panels.py``, ``reacher.py``): for the Reacher, each LaPSRL variant against
the oracle at the same initial states and against TD3 and PPO at equal data (the comparison that carries the
paper's claim) and at their own end; a variant whose model does not learn (:func:`learning_test` on its
one-step model error) gets no claim. The machine of every run is a table (``machines.py``).

Beyond the paper: Gymnasium's Pendulum-v1 in JAX (``panel = "pendulum"``: the Reacher's roles and section,
its own figure ``pendulum.png``; not in Fig. 1), a fitted regret exponent for the bandit
(:func:`fit_exponent`), the sampler's gradient evaluations per episode against the paper's
gradient-complexity bound (:func:`gradient_bound`) and, where the experiment records it, a sampler-accuracy
diagnostic against the exact posterior (``posterior_z2``).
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
    """The seed slices (``V.seeds_A_B``, ``lapsrl_mjx/slices.py``) of sweep ``name`` in ``dirs``, each with
    its episodes (``"icem.seeds_0_25 (100 of 100 episodes)"``): what a sweep has before a variant merges."""
    from lapsrl_mjx import store

    out = []
    for f in sorted(
        {f for d in dirs for f, _ in store.slice_folders(d / name) if (f / store.SUMMARY).exists()}
    ):
        s = store.read_summary(f)
        out.append(f"{f.name} ({s.get('episodes_done', 0)} of {s.get('episodes', '?')} episodes)")
    return out


def make(dirs, out: str | Path, plan_path: str | Path | None = None) -> list[Path]:
    """Draw the three-panel figure (and the Pendulum's) and write ``REPORT.md`` in ``out`` from the sweeps
    found in ``dirs``.

    Returns:
        The written paths (PNG, PDF, the Pendulum's PNG and PDF where it has results, REPORT.md).
    """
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
        why = (
            "its sweep file does not exist yet" if not e.file.exists() else "no results in the given folders"
        )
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
    for s in sweeps:
        if s.metrics and s.entry.panel == "bandit":
            sec, claims["bandit"] = bandit_section(s)
            lines += sec
        elif s.metrics and s.entry.panel == "cartpole":
            sec, claims["cartpole"] = cartpole_section(s)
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
