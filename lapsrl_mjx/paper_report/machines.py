"""REPORT.md's machines: a table of the machine every run ran on, and every set of package versions."""

from __future__ import annotations

from lapsrl_mjx import results
from lapsrl_mjx.paper_report.panels import md_table
from lapsrl_mjx.slices import runs_text

HEADER = ["sweep / variant", "seeds", "episodes", "machine", "platform", "host", "XLA_FLAGS", "environment"]


def _cell(text) -> str:
    return str(text).replace("|", "\\|") if text not in (None, "") else "-"


def _device(d: dict, env: dict | None) -> tuple[str, ...]:
    """``(machine, platform, host, XLA flags, environment)`` of a summary's ``device`` and ``environment``."""
    env_text = "; ".join(f"{k} = {v}" for k, v in (env or {}).items())
    machine = f"{d['device_count']} x {d['device_kind']}"
    return tuple(_cell(x) for x in (machine, d["platform"], d["host"], d.get("xla_flags"), env_text))


def _all(summary: dict, key: str, fmt) -> str:
    return fmt(summary[key]) if summary.get(key) else "all"


def _run_rows(record: dict, seeds: str, episodes: str) -> list[tuple[str, ...]]:
    """``[(seeds, episodes, machine, ...)]`` of one run: a row per span of calls on one machine."""
    env = record.get("environment")
    spans: list[list] = []  # [machine, first episode, last episode]
    for c in results.calls(record):
        m = _device(c["device"], env)
        if spans and spans[-1][0] == m:
            spans[-1][2] = c["to"]
        else:
            spans.append([m, c["from"] + 1, c["to"]])
    if len(spans) < 2:
        return [(seeds, episodes, *_device(record["device"], env))]
    return [(seeds, f"{a}-{b}", *m) for m, a, b in spans]


def _variant_rows(summary: dict) -> list[tuple[str, ...]]:
    """The rows of a variant: of each seed slice where its slices ran on different machines, else its run."""
    seeds = _all(summary, "seeds", lambda s: runs_text(range(s)))
    episodes = _all(summary, "episodes_done", lambda e: f"1-{e}")
    parts = [
        _run_rows(r, runs_text(range(*r["seed_range"])), episodes)
        for r in summary.get("slices") or []
        if r.get("device")
    ]
    if not parts:
        return _run_rows(summary, seeds, episodes)
    if len({tuple(row[1:] for row in p) for p in parts}) < 2:
        return [(seeds, *row[1:]) for row in parts[0]]
    return [row for p in parts for row in p]


def machines_section(sweeps: list) -> list[str]:
    """REPORT.md lines: the table of machines (one row for a sweep whose variants all ran alike) and the
    package versions."""
    rows, ran = [], []  # ran: (sweep name, summary) of every run named
    for s in sweeps:
        if not s.summaries:
            continue
        per = {v: _variant_rows(summ) for v, summ in s.summaries.items()}
        if len({tuple(r) for r in per.values()}) == 1:
            rows += [[s.entry.name, *row] for row in next(iter(per.values()))]
        else:
            rows += [[f"{s.entry.name}/{v}", *row] for v, rs in per.items() for row in rs]
        ran += [(s.entry.name, summ) for summ in s.summaries.values()]
    for s in sweeps:
        for v, p in s.partial.items():
            for (a, b), summ in zip(p.ranges, p.summaries, strict=True):
                episodes = _all(summ, "episodes_done", lambda e: f"1-{e}")
                rows += [
                    [f"{s.entry.name}/{v} (seed slices)", *row]
                    for row in _run_rows(summ, runs_text(range(a, b)), episodes)
                ]
            ran += [(s.entry.name, summ) for summ in p.summaries]
    lines = []
    if rows:
        lines += md_table(HEADER, rows)
        lines += [
            "Episodes: in the runner's units, as the settings' `episodes` count them (PPO's unit is a",
            "training iteration; the Reacher table counts its episodes).",
            "",
        ]
    versions = {}
    for name, summ in ran:
        versions.setdefault(", ".join(f"{k} {x}" for k, x in summ["versions"].items()), name)
    if len(versions) == 1:
        lines += ["Versions: " + next(iter(versions)), ""]
    elif versions:
        lines += ["Versions (with the first sweep that ran on each set):", ""]
        lines += [f"- {name}: {text}" for text, name in versions.items()] + [""]
    return lines
