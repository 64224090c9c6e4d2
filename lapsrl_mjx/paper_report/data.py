"""Reading the sweeps of the paper's figure: their folders, results, curves and agents' returns."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from lapsrl_mjx import store
from lapsrl_mjx.results import variant_config
from lapsrl_mjx.stats import mean_se

DIMENSIONS = {"bandit": 2, "cartpole": 20}
FIGURE = "paper_fig1"
PAPER_ALPHAS = (100.0, 1000.0, 10000.0)  # Cartpole: the paper's alpha / n
LOG_BINS = 60  # agents' panels: curves longer than this many episodes are means over log-spaced bins


@dataclasses.dataclass(frozen=True)
class AgentPanel:
    """A panel of agents against an oracle: what differs between the Reacher's and the Pendulum's."""

    heading: str
    lapsrl: str  # the experiment of its LaPSRL agent
    states: tuple[str, ...]  # the metrics of each episode's initial state
    error: str  # what ``model_error`` measures, and its unit
    unit: str
    claim: tuple[str, str]  # two lines of REPORT.md


AGENT_PANELS = {
    "reacher": AgentPanel(
        "(c) Reacher",
        "reacher",
        ("init_qpos", "init_qvel"),
        "fingertip error",
        "m",
        (
            "The paper's claim (LaPSRL learns very quickly; TD3 does not learn an equally good policy in a",
            "similar time; PPO is much less data efficient) is about what each agent learns from the same",
        ),
    ),
    "pendulum": AgentPanel(
        "Pendulum-v1",
        "pendulum",
        ("init_state",),
        "angle error",
        "rad",
        (
            "The paper's Reacher claim, carried to the Pendulum (LaPSRL learns very quickly; TD3 does not",
            "learn an equally good policy in a similar time), is about what each agent learns from the same",
        ),
    ),
}


def find_sweeps(dirs: list[Path]) -> dict[str, Path]:
    """``{sweep name: folder}`` of every folder in ``dirs`` holding ``sweep.json``, or of its subfolders."""
    found = {}
    for d in map(Path, dirs):
        if not d.is_dir():
            raise FileNotFoundError(f"{d}: no such folder")
        for c in store.sweep_folders(d):
            found.setdefault(store.read_json(c / store.SWEEP_FILE)["name"], c)
    return found


def episode_returns(experiment: str, metrics: dict[str, np.ndarray]) -> np.ndarray:
    """Per-episode returns ``[seeds, episodes]`` of an agent (``Experiment.per_episode``)."""
    from lapsrl_mjx import experiments

    view = experiments.get(experiment).per_episode(metrics)
    if "return" not in view or np.ndim(view["return"]) != 2:
        raise KeyError(
            f"experiment {experiment!r}: its per-episode metrics hold no 'return' [seeds, episodes]"
        )
    return np.asarray(view["return"], np.float64)


def log_binned(values: np.ndarray, bins: int = LOG_BINS) -> tuple[np.ndarray, np.ndarray]:
    """``values [seeds, E]`` -> ``(x [K], v [seeds, K])``: means over log-spaced episode bins, ``x`` their
    geometric centre; at most ``bins`` episodes are returned as they are."""
    v = np.asarray(values, np.float64)
    episodes = v.shape[1]
    if episodes <= bins:
        return np.arange(1, episodes + 1, dtype=np.float64), v
    edges = np.unique(np.round(np.geomspace(1, episodes + 1, bins + 1)).astype(int))  # 1-based, [a, b)
    x = np.sqrt(edges[:-1] * (edges[1:] - 1.0))
    cols = [v[:, a - 1 : b - 1].mean(1) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return x, np.stack(cols, axis=1)


@dataclasses.dataclass
class Partial:
    """A variant present only as finished seed slices: their metrics concatenated over seeds in order."""

    experiment: str
    metrics: dict
    seed_ids: np.ndarray  # [rows], int
    seeds: int  # the sweep's seed count
    summaries: list  # each slice's summary.json
    ranges: list  # each slice's (A, B): seeds A .. B-1

    def seed_text(self) -> str:
        """``"seeds 0-4, 10-19 of 50"``."""
        from lapsrl_mjx.slices import runs_text

        return f"seeds {runs_text(self.seed_ids)} of {self.seeds}"


@dataclasses.dataclass
class Sweep:
    entry: object  # plan.Entry
    folder: Path | None
    sweep: dict | None = None
    metrics: dict | None = None
    summaries: dict | None = None
    partial: dict = dataclasses.field(default_factory=dict)  # {variant: Partial} (agents)


def partial_variants(dirs: list[Path], name: str, whole) -> dict[str, Partial]:
    """``{variant: Partial}`` of sweep ``name``'s finished seed slices in ``dirs`` whose variant is not in
    ``whole``; overlapping slices, and variants whose slices hold different metrics, are left out."""
    from lapsrl_mjx.slices import concatenated

    found: dict[str, dict] = {}
    for d in map(Path, dirs):
        for folder, (v, a, b) in store.slice_folders(d / name):
            if v in whole or not store.has_result(folder):
                continue
            summary = store.read_summary(folder)
            if store.ran_all(summary):
                found.setdefault(v, {}).setdefault((a, b), (folder, summary))
    out = {}
    for variant, ranges in found.items():
        kept, end = [], 0
        for a, b in sorted(ranges):
            if a >= end:
                kept.append((a, b))
                end = b
        try:
            metrics = concatenated([ranges[r][0] for r in kept])
        except ValueError:
            continue
        summaries = [ranges[r][1] for r in kept]
        ids = np.concatenate([np.arange(a, b) for a, b in kept])
        first = summaries[0]
        out[variant] = Partial(first["experiment"], metrics, ids, first["seeds"], summaries, kept)
    return out


def load_sweeps(plan, found: dict[str, Path], dirs=()) -> list[Sweep]:
    """One :class:`Sweep` per plan entry, in order (empty where ``found`` lacks it); for the agents, also
    the variants that ``dirs`` hold only as finished seed slices."""
    out = []
    for e in plan:
        folder = found.get(e.name)
        s = Sweep(e, None)
        if folder is not None:
            sweep, metrics, summaries = store.read(folder)
            if metrics:
                s = Sweep(e, folder, sweep, metrics, summaries)
        if e.role == "agents":
            found_partial = partial_variants(list(dirs), e.name, set(s.metrics or ()))
            s.partial = {v: p for v, p in found_partial.items() if not e.variants or v in e.variants}
        out.append(s)
    return out


def file_variants(path) -> list[str]:
    """The variants a sweep file declares, in order; none where it does not load."""
    from lapsrl_mjx import sweeps

    try:
        return list(sweeps.load(path).declared)
    except sweeps.SweepError:
        return []


def unfinished(s: Sweep) -> list[str]:
    """``"V: N of E episodes"`` or ``"V: not run"`` for each incomplete variant of a present sweep (of its
    file's and ``sweep.json``'s, or the plan entry's); those in seed slices are left to :func:`sliced`."""
    if not s.sweep:
        return []
    wanted = list(s.entry.variants or dict.fromkeys([*file_variants(s.entry.file), *s.sweep["variants"]]))
    out = []
    for name in wanted:
        summary = (s.summaries or {}).get(name)
        if summary is None and name in s.partial:
            continue
        if summary is None:
            out.append(f"{name}: not run")
            continue
        if "episodes" in summary and not store.ran_all(summary):
            out.append(f"{name}: {store.episodes_done(summary)} of {summary['episodes']} episodes")
    return out


def sliced(s: Sweep) -> list[str]:
    """``"V: seeds 0-17, 41-49 of 50"`` for each variant of a sweep present only as finished seed slices."""
    return [f"{name}: {p.seed_text()}" for name, p in s.partial.items()]


def panel_curves(s: Sweep):
    """``{variant: (x, values [seeds, points], xlabel, ylabel)}`` of panel (a) or (b)."""
    from lapsrl_mjx import experiments

    exp = experiments.get(s.sweep["experiment"])
    out = {}
    for name, m in s.metrics.items():
        p = exp.panels(m, variant_config(exp, s.sweep["variants"][name]))[0]
        out[name] = (p.x, p.values, p.xlabel, p.ylabel)
    return out


def _oracle_metrics(sweeps: list[Sweep], panel: str) -> dict | None:
    """The metrics of the ``panel`` oracle sweep's first variant, or ``None``."""
    for s in sweeps:
        if s.entry.panel == panel and s.entry.role == "oracle" and s.metrics:
            return next(iter(s.metrics.values()))
    return None


def oracle_level(sweeps: list[Sweep], panel: str):
    """``(level, s.e., random level)`` of the ``panel`` oracle's first variant (random ``nan`` if absent), or
    ``None``."""
    m = _oracle_metrics(sweeps, panel)
    if m is None:
        return None
    mean, se = mean_se(np.asarray(m["return"], np.float64).mean(1))
    rnd = float(np.mean(m["random_return"])) if "random_return" in m else float("nan")
    return float(mean), float(se), rnd


def agent_variants(sweeps: list[Sweep], panel: str):
    """``(label, experiment, metrics, seed_ids)`` of every ``panel`` agent variant, in plan order: whole
    variants (``seed_ids`` ``None``), then those only in seed slices."""
    for s in sweeps:
        if s.entry.panel != panel or s.entry.role != "agents":
            continue
        whole, prefix = s.metrics or {}, s.entry.label or s.entry.name
        many = len(whole) + len(s.partial) > 1
        for name, m in whole.items():
            yield (f"{prefix}: {name}" if many else (s.entry.label or name)), s.sweep["experiment"], m, None
        for name, p in s.partial.items():
            yield f"{prefix}: {name} ({p.seed_text()})", p.experiment, p.metrics, p.seed_ids


def agent_returns(sweeps: list[Sweep], panel: str) -> dict[str, np.ndarray]:
    """``{label: returns [seeds, episodes]}`` of every ``panel`` agent variant present."""
    return {label: episode_returns(exp, m) for label, exp, m, _ in agent_variants(sweeps, panel)}


def same_state_regret(sweeps: list[Sweep], panel: str) -> dict[str, np.ndarray]:
    """``{label: regret [seeds, episodes]}`` against the oracle on each seed-episode's own initial state, for
    the agents that record their states where the oracle ran their seeds and episodes on the same states."""
    from lapsrl_mjx.experiments.reacher_oracle import regret_vs_oracle

    oracle, states = _oracle_metrics(sweeps, panel), AGENT_PANELS[panel].states
    out: dict[str, np.ndarray] = {}
    if oracle is None or not set(states) <= set(oracle):
        return out
    for label, _, m, seed_ids in agent_variants(sweeps, panel):
        if not set(states) <= set(m) or m["return"].ndim != 2:
            continue
        try:
            out[label] = regret_vs_oracle(m, oracle, seed_ids, states)
        except ValueError:  # too few oracle seeds or episodes, or other initial states
            continue
    return out
