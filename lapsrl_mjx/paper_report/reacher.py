"""REPORT.md's panel (c) and the Pendulum's: the agents' table, our claims, and each LaPSRL variant's
comparisons; a variant whose model does not learn (``stats.learning_test``) gets no claim."""

from __future__ import annotations

import dataclasses

import numpy as np

from lapsrl_mjx.paper_report.data import (
    AGENT_PANELS,
    Sweep,
    agent_variants,
    episode_returns,
    mean_se,
    oracle_level,
    same_state_regret,
)
from lapsrl_mjx.paper_report.panels import _fmt, _z, md_table
from lapsrl_mjx.paper_report.stats import LEARNS_MIN_FALL, LEARNS_Z, learning_test

NAN2 = (float("nan"), float("nan"))


@dataclasses.dataclass
class Agent:
    """One agent variant's figures: ``(mean, s.e.)`` over seeds of per-seed means."""

    label: str
    lapsrl: bool  # else a baseline (TD3, PPO)
    seeds: int
    episodes: int
    first: tuple  # return over the first tenth of its own episodes
    last: tuple  # ... over the last tenth
    equal: tuple  # ... over the last tenth of the shortest agent's run
    same: tuple = NAN2  # regret against the oracle on the same initial states, last tenth
    learn: dict | None = None  # stats.learning_test of model_error
    nll: dict | None = None  # the same of train_nll

    @property
    def fails(self) -> bool:
        """Its model was tested and does not learn."""
        return self.learn is not None and self.learn["learns"] is False


def _model_tests(m: dict) -> tuple[dict | None, dict | None]:
    """``(learning test of model_error, the same of train_nll over the episodes with data)``."""
    if "model_error" not in m:
        return None, None
    learn = learning_test(m["model_error"])
    nll = None
    if "train_nll" in m:
        v = np.asarray(m["train_nll"], np.float64)
        if "num_data" in m:
            v = np.where(np.asarray(m["num_data"]) > 0, v, np.nan)
        nll = learning_test(v)
    return learn, nll


def agents_of(sweeps: list[Sweep], panel: str) -> tuple[list[Agent], int, int]:
    """``(agents, short, ks)``: every ``panel`` agent variant, ``short`` the fewest episodes of any, ``ks``
    its tenth (the equal-data window)."""
    found = [(label, exp, m, episode_returns(exp, m)) for label, exp, m, _ in agent_variants(sweeps, panel)]
    same = same_state_regret(sweeps, panel)
    short = min((r.shape[1] for *_, r in found), default=0)
    ks = max(1, short // 10)
    out = []
    for label, exp, m, r in found:
        k = max(1, r.shape[1] // 10)
        means = [mean_se(w.mean(1)) for w in (r[:, :k], r[:, -k:], r[:, short - ks : short])]
        a = Agent(label, exp == AGENT_PANELS[panel].lapsrl, *r.shape, *means)
        if label in same:
            a.same = mean_se(same[label][:, -k:].mean(1))
        if a.lapsrl:
            a.learn, a.nll = _model_tests(m)
        out.append(a)
    return out, short, ks


def _learn_cell(a: Agent) -> str:
    if a.learn is None:
        return "n/a" if not a.lapsrl else "untested (no model_error)"
    word = {True: "yes", False: "no", None: "untested"}[a.learn["learns"]]
    return f"{word}: {a.learn['first']:#.3g} -> {a.learn['last']:#.3g}"


def _nll_cell(a: Agent) -> str:
    return f"{a.nll['first']:#.3g} -> {a.nll['last']:#.3g}" if a.nll else "n/a"


def agents_section(sweeps: list[Sweep], panel: str) -> tuple[list[str], list[str], list[str]]:
    """``(REPORT.md lines, our claims, the per-variant claims table)`` of ``panel``'s agents."""
    spec, oracle = AGENT_PANELS[panel], oracle_level(sweeps, panel)
    agents, short, ks = agents_of(sweeps, panel)
    lines = [f"### {spec.heading}", ""]
    if oracle is not None:
        rnd = f"; random policy {oracle[2]:.3f}." if np.isfinite(oracle[2]) else "."
        lines += [
            f"iCEM oracle in the true dynamics: return {oracle[0]:.3f} ± {oracle[1]:.3f} (mean over seeds of",
            f"the per-seed mean over episodes){rnd}",
            "Regret = oracle level - return.",
            "",
        ]
    if not agents:
        return lines + ["No agent results (LaPSRL and its baselines) yet.", ""], [], []
    window = f"episodes {short - ks + 1}-{short}"
    rows = []
    for a in agents:
        reg = (oracle[0] - a.last[0]) if oracle else float("nan")
        rows.append(
            [a.label, a.seeds, a.episodes, float(a.first[0]), float(a.last[0]), float(a.last[1]), reg]
            + [float(a.same[0]), float(a.same[1]), float(a.equal[0]), float(a.equal[1])]
            + [_learn_cell(a), _nll_cell(a)]
        )
    lines += md_table(
        ["agent", "seeds", "episodes", "return, first 10%", "return, last 10%", "s.e."]
        + ["regret, last 10%", "same-state regret, last 10%", "s.e.", f"return, {window}", "s.e."]
        + [f"model learns: one-step error ({spec.unit}), first 10% -> last 10%"]
        + ["train NLL, first 10% -> last 10%"],
        rows,
    )
    lines += [
        "Same-state regret: the oracle's return on each seed-episode's own initial state minus the",
        "agent's (n/a where the oracle sweep has fewer seeds or episodes than the agent, and for the",
        f"baselines ({_names(agents)}), whose longer runs the oracle does not run).",
        f"Episodes {short - ks + 1}-{short}: the last tenth of the shortest agent's run, the same data",
        "(env steps) for every agent.",
        f"Model learns: the LaPSRL sample's one-step {spec.error} on each episode's own transitions (which",
        "it was not conditioned on), mean over seeds of its mean over the first and the last tenth of the",
        f"episodes; yes where the paired fall over seeds exceeds {LEARNS_Z:g} s.e. and is at least",
        f"{LEARNS_MIN_FALL:.0%} of the first tenth's level (`paper_report.stats.learning_test`). Train NLL:",
        "the sample's mean NLL per transition on the data it was conditioned on (episodes with data),",
        "shown beside it, not tested.",
        "",
    ]
    claims = _ranking(agents, oracle) + _best_at_equal_data(agents, window)
    table = _variant_table(agents, window, spec)
    if table:
        lap = [a for a in agents if a.lapsrl]
        claims.append(
            f"which comparison carries the claim: LaPSRL against {_names(agents)} at equal data ({window}); "
            f"each LaPSRL variant's comparisons with the oracle at the same states, with {_names(agents)} at "
            "equal data and at their own end, in the table below: "
            + "; ".join(f"{a.label}: {_verdict(a, agents)}" for a in lap)
        )
    return lines, claims, table


def pendulum_section(sweeps: list[Sweep], figure: bool) -> list[str]:
    """REPORT.md's Pendulum section (``figure``: ``pendulum.png`` was drawn)."""
    sec, ours, table = agents_section(sweeps, "pendulum")
    lines = [
        "## Beyond the paper: Pendulum-v1",
        "",
        "Gymnasium's Pendulum-v1 swing-up in JAX: the Reacher's model-based LaPSRL agent, the iCEM oracle in",
        "the true dynamics on the agents' initial states and TD3 (`sweeps/pendulum*.toml`); not in Fig. 1.",
    ]
    lines += [
        f"{s.entry.label} acts at random for its first {v['learning_starts']:,} env steps (its "
        "`learning_starts`): the equal-data window falls within them when LaPSRL's run is shorter."
        for s in sweeps
        if s.entry.panel == "pendulum" and s.sweep
        for v in s.sweep["variants"].values()
        if "learning_starts" in v
    ] + [""]
    lines += ["![Pendulum-v1](pendulum.png) ([PDF](pendulum.pdf))", ""] if figure else []
    return lines + sec + [f"- {c}" for c in ours] + [""] * bool(ours) + table


def _ranking(agents: list[Agent], oracle) -> list[str]:
    """Every agent by its final regret (without an oracle, its final return), best first."""
    if oracle is not None:
        head, key = "ours, lowest final regret first: ", lambda a: oracle[0] - a.last[0]
    else:
        head, key = "ours, highest final return first: ", lambda a: a.last[0]
    sign = 1.0 if oracle is not None else -1.0
    ranked = sorted(agents, key=lambda a: (not np.isfinite(key(a)), sign * key(a)))  # non-finite last
    note = lambda a: " (its model does not learn)" if a.fails else ""  # noqa: E731
    return [
        head
        + "; ".join(f"{a.label} {_fmt(float(key(a)))} after {a.episodes} episodes{note(a)}" for a in ranked)
    ]


def _baselines(agents: list[Agent]) -> list[Agent]:
    return [a for a in agents if not a.lapsrl]


def _names(agents: list[Agent]) -> str:
    """The baselines' labels: ``"TD3 and PPO"``."""
    return " and ".join(o.label for o in _baselines(agents)) or "the baselines"


def _zs(a: Agent, field: str, agents: list[Agent]) -> list[tuple[Agent, float]]:
    """``[(baseline, z)]``: the variant's return ``field`` (``"equal"``, ``"last"``) against each one's."""
    return [(o, _z(*getattr(a, field), *getattr(o, field))) for o in _baselines(agents)]


def _best_at_equal_data(agents: list[Agent], window: str) -> list[str]:
    """The best LaPSRL variant not known not to learn, against each baseline at equal data."""
    lap = [a for a in agents if a.lapsrl]
    if not lap or not _baselines(agents):
        return []
    fit = sorted((a for a in lap if not a.fails), key=lambda a: -a.equal[0])
    if not fit:
        return [f"at the same data ({window}): no LaPSRL variant whose model learns: no claim"]
    best = fit[0]
    parts = [
        f"{o.label} {_fmt(float(o.equal[0]))} ({z:+.1f} s.e.: {_word(z)})"
        for o, z in _zs(best, "equal", agents)
    ]
    return [
        f"at the same data ({window}): {best.label} returns {_fmt(float(best.equal[0]))}; " + "; ".join(parts)
    ]


def _verdict(a: Agent, agents: list[Agent]) -> str:
    """A LaPSRL variant's verdict on the paper's claim, from the equal-data comparison."""
    if a.fails:
        return "does not learn: no claim"
    zs = _zs(a, "equal", agents)
    if not zs:
        return "n/a (no baseline results)"
    word = "agrees" if all(z > 2 for _, z in zs) else "differs"
    if a.learn is None or a.learn["learns"] is None:
        word += " (model learning untested)"
    return word


def _side(z: float) -> str:
    return "higher" if z > 2 else ("lower" if z < -2 else "within 2 s.e.")


def _variant_table(agents: list[Agent], window: str, spec) -> list[str]:
    """The per-variant claims table: the oracle at the same states, the baselines at equal data and at their
    own end."""
    lap, base = [a for a in agents if a.lapsrl], _baselines(agents)
    if not lap:
        return []
    own = ", ".join(
        f"{o.label} episodes {o.episodes - max(1, o.episodes // 10) + 1}-{o.episodes}" for o in base
    )
    rows = []
    for a in lap:
        same = f"{_fmt(float(a.same[0]))} ± {_fmt(float(a.same[1]))}" if np.isfinite(a.same[0]) else "n/a"
        equal = (
            f"{_fmt(float(a.equal[0]))} ("
            + ", ".join(f"{o.label} {z:+.1f} s.e." for o, z in _zs(a, "equal", agents))
            + ")"
        )
        end = (
            f"{_fmt(float(a.last[0]))} ("
            + "; ".join(
                f"{o.label} {_fmt(float(o.last[0]))}: {z:+.1f} s.e., {_side(z)}"
                for o, z in _zs(a, "last", agents)
            )
            + ")"
        )
        compared = [equal, end] if base else ["n/a", "n/a"]
        rows.append([a.label, _learn_cell(a), same, *compared, _verdict(a, agents)])
    lines = [f"### {spec.heading}: each LaPSRL variant", ""]
    lines += md_table(
        ["LaPSRL variant", "model learns", "(1) oracle at the same states: regret, last 10%"]
        + [f"(2) {_names(agents)} at equal data ({window}): return, z against each (carries the claim)"]
        + [f"(3) {_names(agents)} at their own end (last 10%: {own or 'none'}): return, z against each"]
        + ["verdict"],
        rows,
    )
    each = ("both " if len(base) > 1 else "") + " and ".join(f"{o.label}'s" for o in base)
    return lines + [
        *spec.claim,
        "data, so (2) carries it: a variant agrees where its return over the equal-data window is above",
        f"{each} over the same episodes by more than 2 combined standard errors (z). (1) says",
        "how far its policy is from the oracle's on the same initial states; (3) how it stands against",
        f"{_names(agents)} at the end of their own, longer runs (no verdict: the paper claims nothing of "
        "it).",
        "A variant whose model does not learn (column 'model learns') gets no claim, whatever its returns.",
        "",
    ]


def _word(z: float) -> str:
    return "agrees" if z > 2 else "differs"
