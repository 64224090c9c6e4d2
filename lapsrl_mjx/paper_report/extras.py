"""REPORT.md's sections beyond the paper (sampler cost, sampler accuracy), settings and wall times."""

from __future__ import annotations

import json

import numpy as np

from lapsrl_mjx import experiments, settings
from lapsrl_mjx.paper_report.data import DIMENSIONS, Sweep
from lapsrl_mjx.paper_report.panels import md_table
from lapsrl_mjx.paper_report.stats import data_counts, gradient_bound
from lapsrl_mjx.results import variant_config
from lapsrl_mjx.slices import runs_text


def _with_dimension(sweeps: list[Sweep]):
    """``(sweep, d, variant, metrics)`` of every variant whose posterior dimension d is known."""
    for s in sweeps:
        if s.metrics and s.sweep["experiment"] in DIMENSIONS:
            for name, m in s.metrics.items():
                yield s, DIMENSIONS[s.sweep["experiment"]], name, m


def gradient_section(sweeps: list[Sweep]) -> list[str]:
    """REPORT.md lines: each LaPSRL variant's gradient evaluations per episode against the bound G(n)."""
    lines = [
        "### Sampler cost against the gradient-complexity bound",
        "",
        "Measured: per-datum gradient evaluations of SARAH-LD per episode (`grad_evals`, mean over seeds;",
        "capped by `max_steps`). Bound: the paper's gradient complexity of one sample (its Corollary",
        "`corr:sample_complexity`, the second corollary of the main text, from Theorem 'Corollary 2.1 of",
        "Kinoshita and Suzuki' with gamma = n), constants and log factors left out:",
        "G(n) = (n + d sqrt(n) / eps) * n^2 L^2 / alpha^2, with the sweep's alpha = alpha_per_n * n,",
        'L (alpha / n for "alpha/n": then the last factor is 1) and eps; d = 2 (bandit), 20 (Cartpole);',
        "n = data the sample conditioned on. Slopes: least squares of log cost on log n over the episodes",
        "with n > 0.",
        "",
    ]
    rows = []
    for s, d, name, m in _with_dimension(sweeps):
        cfg = variant_config(experiments.get(s.sweep["experiment"]), s.sweep["variants"][name])
        if cfg.agent != "lapsrl" or "grad_evals" not in m:
            continue
        n = data_counts(s.sweep["experiment"], m, cfg)
        ep = np.arange(1, n.shape[1] + 1)
        meas = np.asarray(m["grad_evals"], np.float64).mean(0)
        nm = n.mean(0)
        bound = gradient_bound(nm, cfg.schedule, d, ep)
        ok = (nm > 0) & (meas > 0) & np.isfinite(bound) & (bound > 0)
        if ok.sum() < 2:
            continue
        last = np.flatnonzero(ok)[-1]
        sm = np.polyfit(np.log(nm[ok]), np.log(meas[ok]), 1)[0]
        sb = np.polyfit(np.log(nm[ok]), np.log(bound[ok]), 1)[0]
        figures = (nm[last], meas[last], bound[last], meas[last] / bound[last], sm, sb)
        cap = float(np.mean(m["capped"])) if "capped" in m else float("nan")
        rows.append([f"{s.entry.name}/{name}", *map(float, figures), cap])
    if not rows:
        return lines + [
            "No bandit or Cartpole LaPSRL variant with `grad_evals` present (the Reacher's sampler runs",
            "the paper's fixed number of steps every sampling, `fixed_steps`, not the schedule's count).",
            "",
        ]
    return lines + md_table(
        ["variant", "n (last episode)", "measured", "bound G(n)", "measured / bound"]
        + ["slope measured", "slope bound", "cap bound (share)"],
        rows,
    )


def accuracy_section(sweeps: list[Sweep]) -> list[str]:
    """REPORT.md lines: the samples' whitened distance from the exact posterior (``posterior_z2 / d``)."""
    lines = ["### Sampler accuracy against the exact posterior", ""]
    rows = []
    for s, d, name, m in _with_dimension(sweeps):
        if "posterior_z2" not in m:
            continue
        z = np.asarray(m["posterior_z2"], np.float64) / d
        e = z.shape[1]
        pick = (0, e // 4, e // 2, e - 1)
        rows.append([f"{s.entry.name}/{name}", d, e] + [float(z[:, i].mean()) for i in pick])
    if rows:
        return (
            lines
            + ["Mean over seeds of (theta - m)' Lambda (theta - m) / d (1 for exact draws), at episodes", ""]
            + md_table(["variant", "d", "episodes E", "1", "E/4 + 1", "E/2 + 1", "E"], rows)
        )
    return lines + [
        "No variant of these sweeps recorded `posterior_z2` (only Gaussian-prior bandit and Cartpole",
        "variants do: the squared Mahalanobis distance of the played sample from the exact conjugate",
        "posterior given the same data; mean d for exact draws).",
        "",
    ]


def settings_section(s: Sweep) -> list[str]:
    """REPORT.md lines: a sweep's settings shared by every variant, then each variant's own."""
    configs = dict(s.sweep["variants"])
    configs |= {n: p.summaries[0]["config"] for n, p in s.partial.items() if p.summaries[0].get("config")}
    variants = {n: settings.leaves(v) for n, v in configs.items()}  # parts as dotted names
    keys = sorted({k for v in variants.values() for k in v})
    first = variants[next(iter(variants))]
    shared = {k: first.get(k) for k in keys if len({json.dumps(v.get(k)) for v in variants.values()}) == 1}
    lines = [
        f"**{s.entry.name}** (`{s.sweep.get('path')}`, experiment `{s.sweep['experiment']}`): "
        f"{s.sweep['seeds']} seeds, {s.sweep['episodes']} episodes, chunk {s.sweep['chunk']}, "
        f"base seed {s.sweep['seed']}.",
        "",
        "Shared: " + ", ".join(f"`{k} = {json.dumps(v)}`" for k, v in shared.items()),
        "",
    ]
    for name, v in variants.items():
        diff = {k: v.get(k) for k in keys if k not in shared}
        chunk = ((s.summaries or {}).get(name) or {}).get("chunk", s.sweep["chunk"])
        lines.append(
            f"- `{name}`: "
            + (", ".join(f"`{k} = {json.dumps(x)}`" for k, x in diff.items()) or "(shared only)")
            + (f"; ran in chunks of {chunk} episodes" if chunk != s.sweep["chunk"] else "")
            + (f" ({s.partial[name].seed_text()}, seed slices)" if name in s.partial else "")
        )
    return lines + [""]


def program_runs(s: Sweep) -> dict[tuple, float]:
    """``{(members, seeds): chunk seconds}`` of every program run in a sweep, each once: a whole variant's
    (``seeds`` ``None``) and each seed slice's (``seeds`` ``(A, B)``); ``members`` the variants it ran."""
    whole = s.summaries or {}
    ranges = {v: {tuple(r["seed_range"]) for r in summ.get("slices") or ()} for v, summ in whole.items()}
    ranges |= {v: set(p.ranges) for v, p in s.partial.items()}
    slice_runs = [
        (v, tuple(r["seed_range"]), r.get("group"), r.get("chunk_time_s") or 0.0)
        for v, summ in whole.items()
        for r in summ.get("slices") or ()
    ]
    slice_runs += [
        (v, ab, summ.get("group"), sum(summ.get("chunk_times_s") or []))
        for v, p in s.partial.items()
        for ab, summ in zip(p.ranges, p.summaries, strict=True)
    ]
    runs: dict[tuple, float] = {}
    for v, summ in whole.items():
        if not summ.get("slices"):
            members = tuple(m for m in summ.get("group") or () if m in whole) or (v,)
            runs.setdefault((members, None), sum(summ.get("chunk_times_s") or []))
    for v, ab, group, chunks in slice_runs:
        members = tuple(m for m in group or () if ab in ranges.get(m, ())) or (v,)
        runs.setdefault((members, ab), chunks)
    return runs


def _members(summaries: dict) -> dict[str, tuple]:
    """``{variant: the whole variants that ran as one program with it}`` (for one merged from seed slices,
    those beside it in every slice); a member whose own set differs is left out."""

    def own(name, summary):
        if summary.get("slices"):
            shared = set(summaries)
            for r in summary["slices"]:
                shared &= set(r.get("group") or (name,))
            return shared | {name}
        return {m for m in summary.get("group") or () if m in summaries} | {name}

    sets = {n: own(n, v) for n, v in summaries.items()}
    return {n: tuple(m for m in summaries if m in sets[n] and sets[m] == sets[n]) for n in summaries}


def _program(members) -> str:
    return " + ".join(members) + (" (one program)" if len(members) > 1 else "")


def wall_times_section(sweeps: list[Sweep], ledgers: list[dict]) -> list[str]:
    """REPORT.md lines: each sweep's wall time over the reproduce calls (``ledgers``) and its chunk times,
    and a row for each seed slice of a variant present only as slices."""
    calls = {}
    for led in ledgers:
        for name, rec in led.get("sweeps", {}).items():
            calls.setdefault(name, []).extend(rec.get("calls", []))
    rows, shared = [], []
    runs = {s.entry.name: program_runs(s) for s in sweeps}
    for s in sweeps:
        if not s.summaries:
            continue
        entries, seen, programs = [], set(), _members(s.summaries)
        for n, v in s.summaries.items():
            members = programs[n]
            if members in seen:
                continue
            seen.add(members)
            resumed = f" (from ep. {v['resumed_from']})" if v.get("resumed_from") else ""
            merged = f" (the last calls of {len(v['slices'])} seed slices)" if v.get("slices") else ""
            entries.append(f"{_program(members)} {v['wall_time_s']:.1f}{resumed}{merged}")
        chunks = sum(t for (m, _), t in runs[s.entry.name].items() if set(m) <= set(s.summaries))
        c = calls.get(s.entry.name, [])
        total = f"{sum(x.get('wall_time_s', 0.0) for x in c):.1f} over {len(c)} call(s)" if c else "n/a"
        last = float(s.sweep.get("wall_time_s") or float("nan"))
        rows.append([s.entry.name, total, chunks, last, "; ".join(entries)])
    for s in sweeps:
        done = set()
        for v, p in s.partial.items():
            for a, b in p.ranges:
                key, chunks = next(
                    (k, t) for k, t in runs[s.entry.name].items() if k[1] == (a, b) and v in k[0]
                )
                if key in done:
                    continue
                done.add(key)
                label = f"{_program(key[0])} (seeds {runs_text(range(a, b))} of {p.seeds}, seed slice)"
                rows.append([f"{s.entry.name} (partial)", "n/a", chunks, float("nan"), label])
                shared += [
                    f"{m}'s seeds {runs_text(range(a, b))}" for m in key[0] if m in (s.summaries or {})
                ]
    head = ["sweep", "reproduce: wall time (s)", "chunks, all calls (s)", "last `run` (s)", "variants (s)"]
    lines = md_table(head, rows)
    if shared:
        lines += [
            "A whole variant's seed slice that ran as one program with variants still in slices ("
            + ", ".join(shared)
            + ") is counted in that slice's row, not in its sweep's.",
            "",
        ]
    return lines
