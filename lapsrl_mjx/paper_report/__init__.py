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

Beyond the paper: a fitted regret exponent for the bandit (:func:`fit_exponent`), the sampler's gradient
evaluations per episode against the paper's gradient-complexity bound (:func:`gradient_bound`) and, where
the experiment records it, a sampler-accuracy diagnostic against the exact posterior (``posterior_z2``).
"""

from __future__ import annotations

import json
from pathlib import Path

from lapsrl_mjx import results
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
from lapsrl_mjx.paper_report.figure import draw_figure
from lapsrl_mjx.paper_report.panels import bandit_section, cartpole_section, reacher_section
from lapsrl_mjx.paper_report.stats import fit_exponent, gradient_bound

__all__ = [
    "Sweep",
    "episode_returns",
    "find_sweeps",
    "fit_exponent",
    "gradient_bound",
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
    """Draw the three-panel figure and write ``REPORT.md`` in ``out`` from the sweeps found in ``dirs``.

    Returns:
        The written paths (PNG, PDF, REPORT.md).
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
    sec, claims["reacher"] = reacher_section(sweeps)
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
    lines += ["", "## Beyond the paper", ""]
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
    return written + [md]


def _machine(d: dict) -> str:
    flags = f", XLA_FLAGS {d['xla_flags']}" if d.get("xla_flags") else ""
    return f"{d['device_count']} x {d['device_kind']} ({d['platform']}), host {d['host']}{flags}"


def _run_machine(record: dict) -> str:
    """A run's machine, with what its summary records of its environment's build (``environment``); the
    machine of each call's episodes where the calls that resumed it ran on different ones (its ``calls``
    from episode 0 on: a run resumed from an older checkpoint names only its last call's machine)."""
    env = "".join(f", {k} = {v}" for k, v in (record.get("environment") or {}).items())
    spans: list[list] = []  # [machine, first episode, last episode] of consecutive calls on one machine
    for c in results.calls(record):
        m = _machine(c["device"])
        if spans and spans[-1][0] == m:
            spans[-1][2] = c["to"]
        else:
            spans.append([m, c["from"] + 1, c["to"]])
    if len(spans) < 2:
        return _machine(record["device"]) + env
    return ", then ".join(f"{m} (episodes {a}-{b})" for m, a, b in spans) + env


def _slices_on(parts) -> str:
    """``[((A, B), machine), ...]`` as ``"seeds 0-4 on M; seeds 5-9 on N"``."""
    from lapsrl_mjx.slices import runs_text

    return "; ".join(f"seeds {runs_text(range(a, b))} on {m}" for (a, b), m in parts)


def _variant_machine(summary: dict) -> str:
    """The machine of a variant; of each seed slice, where one merged from slices ran on several (or
    with environments built differently)."""
    parts = [(r["seed_range"], _run_machine(r)) for r in summary.get("slices") or [] if r.get("device")]
    if len({m for _, m in parts}) < 2:
        return parts[0][1] if parts else _run_machine(summary)
    return _slices_on(parts)


def machines_section(sweeps: list) -> list[str]:
    """The machine of each sweep (of each variant, where a record filled by several machines holds variants
    of one sweep that ran on different ones; of each seed slice of a variant merged from slices that ran on
    different ones) and every set of package versions the summaries name."""
    lines, ran = [], []  # ran: (sweep name, summary) of every run named, whole variants and seed slices
    for s in sweeps:
        if not s.summaries:
            continue
        machines = {v: _variant_machine(summ) for v, summ in s.summaries.items()}
        if len(set(machines.values())) == 1:
            lines.append(f"- {s.entry.name}: {next(iter(machines.values()))}")
        else:
            lines += [f"- {s.entry.name}/{v}: {m}" for v, m in machines.items()]
        ran += [(s.entry.name, summ) for summ in s.summaries.values()]
    for s in sweeps:  # variants present only as seed slices: each slice's machine
        for v, p in s.partial.items():
            parts = [(r, _run_machine(summ)) for r, summ in zip(p.ranges, p.summaries, strict=True)]
            lines.append(f"- {s.entry.name}/{v} (seed slices): " + _slices_on(parts))
            ran += [(s.entry.name, summ) for summ in p.summaries]
    versions = {}
    for name, summ in ran:
        versions.setdefault(", ".join(f"{k} {x}" for k, x in summ["versions"].items()), name)
    if len(versions) == 1:
        lines += ["", "Versions: " + next(iter(versions)), ""]
    elif versions:
        lines += ["", "Versions (with the first sweep that ran on each set):", ""]
        lines += [f"- {name}: {text}" for text, name in versions.items()] + [""]
    return lines
