"""REPORT.md's panel sections: a table per panel and the paper's claims beside ours."""

from __future__ import annotations

import numpy as np

from lapsrl_mjx.paper_report.data import (
    PAPER_ALPHAS,
    Sweep,
    agent_returns,
    agent_variants,
    mean_se,
    oracle_level,
    panel_curves,
    same_state_regret,
    variant_config,
)
from lapsrl_mjx.paper_report.stats import fit_exponent


def _fmt(v) -> str:
    if isinstance(v, float):
        if not np.isfinite(v):
            return "n/a"
        return f"{v:.3g}" if (abs(v) >= 1e5 or 0 < abs(v) < 1e-3) else f"{v:.3f}"
    return str(v)


def md_table(header: list[str], rows: list[list]) -> list[str]:
    """A Markdown table (numbers formatted by ``_fmt``) and a blank line."""
    out = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    out += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return out + [""]


def _z(a: float, sa: float, b: float, sb: float) -> float:
    den = np.hypot(sa, sb)
    return float((a - b) / den) if den > 0 else float("nan")


def bandit_section(s: Sweep) -> tuple[list[str], list[str]]:
    """Panel (a): ``(REPORT.md lines, our claims)``: final regret, regret exponent, LaPSRL against PSRL."""
    curves = panel_curves(s)
    rows, fits = [], {}
    for name, (x, v, _, _) in curves.items():
        fit = fit_exponent(x, v)
        fits[name] = fit
        m, se = mean_se(v[:, -1])
        ge = float(np.mean(s.metrics[name]["grad_evals"]))
        rows.append([name, float(m), float(se), fit["b"], f"[{_fmt(fit['lo'])}, {_fmt(fit['hi'])}]", ge])
    T = int(next(iter(curves.values()))[0][-1])
    lines = [f"### (a) Gaussian bandit (`{s.folder}`)", ""]
    lines += md_table(
        [
            "variant",
            f"cumulative regret at T = {T}",
            "s.e.",
            "regret exponent b",
            "95% CI of b",
            "grad evals / episode",
        ],
        rows,
    )
    lines += [
        "Regret exponent: least squares of log(mean cumulative regret) on log T over T >= T_max / 10 (the",
        "first tenth left out as transient), 95% interval from 1000 bootstrap resamples of the seeds.",
        "The paper's bound is O~(sqrt(T)), i.e. b = 0.5 up to logs; a fixed two-armed instance has a",
        "problem-dependent O(log T) regret, so b below 0.5 at large T is expected of a good sampler.",
        "",
    ]
    psrl = next((n for n in curves if s.sweep["variants"][n].get("agent") == "psrl"), None)
    claims = []
    if psrl is not None:
        pm, pse = rows[list(curves).index(psrl)][1:3]
        for r in rows:
            if r[0] == psrl:
                continue
            z = _z(r[1], r[2], pm, pse)
            verdict = "within 2 s.e. of PSRL (agrees)" if abs(z) < 2 else f"{z:+.1f} s.e. from PSRL (differs)"
            claims.append(f"{r[0]}: {r[1]:.2f} ± {r[2]:.2f} against PSRL {pm:.2f} ± {pse:.2f}, {verdict}")
    for name, f in fits.items():
        if np.isfinite(f["lo"]):
            where = (
                "contains 0.5"
                if f["lo"] <= 0.5 <= f["hi"]
                else ("below 0.5" if f["hi"] < 0.5 else "above 0.5")
            )
            claims.append(f"{name}: exponent {f['b']:.2f} [{f['lo']:.2f}, {f['hi']:.2f}], {where}")
    return lines, claims


def cartpole_section(s: Sweep) -> tuple[list[str], list[str]]:
    """Panel (b): ``(REPORT.md lines, our claims)``: shares solved, first solves, the order over alphas."""
    from lapsrl_mjx import experiments

    exp = experiments.get("cartpole")
    rows, med = [], {}
    for name, m in s.metrics.items():
        cfg = variant_config(exp, s.sweep["variants"][name])
        sm = exp.summary(m, cfg)
        cum = np.maximum.accumulate(m["solved"].astype(np.float64), axis=1)[:, -1]
        cm, cse = mean_se(cum)
        med[name] = (sm["episodes to first solve (median)"], sm["ever solved (share)"])
        rows.append(
            [
                name,
                "-" if cfg.agent == "psrl" else cfg.schedule.alpha_per_n,
                float(cm),
                float(cse),
                sm["episodes to first solve (median)"],
                f"{_fmt(sm['episodes to first solve (q25)'])}-{_fmt(sm['episodes to first solve (q75)'])}",
                sm["solved at last episode"],
                sm["grad evals / episode"],
                sm["cap bound (share)"],
            ]
        )
    E = s.sweep["episodes"]
    lines = [f"### (b) Cartpole (`{s.folder}`)", ""]
    lines += md_table(
        [
            "variant",
            "alpha / n",
            f"have solved by episode {E}",
            "s.e.",
            "first solve (median)",
            "q25-q75",
            f"solved in episode {E}",
            "grad evals / episode",
            "cap bound",
        ],
        rows,
    )
    claims = []
    lap = {n: v for n, v in med.items() if s.sweep["variants"][n].get("agent") != "psrl"}
    if lap:
        never = [n for n, (_, ever) in lap.items() if ever < 1.0]
        claims.append(
            "all LaPSRL variants solve the task: "
            + (
                "every run of every variant solved at least once (agrees)"
                if not never
                else "runs that never solved: "
                + ", ".join(f"{n} {1 - lap[n][1]:.0%}" for n in never)
                + " (differs)"
            )
        )
    psrl = next((n for n in med if s.sweep["variants"][n].get("agent") == "psrl"), None)
    if psrl is not None and lap:
        pm = med[psrl][0]
        # a variant that solved is faster than a PSRL that never did
        faster = [n for n, (m, _) in lap.items() if np.isfinite(m) and (not np.isfinite(pm) or m < pm)]
        claims.append(
            f"LaPSRL faster than PSRL: median first solve PSRL {_fmt(pm)} episodes, LaPSRL "
            + ", ".join(f"{n} {_fmt(m)}" for n, (m, _) in lap.items())
            + (" (agrees)" if len(faster) == len(lap) else f" ({len(faster)} of {len(lap)} faster: differs)")
        )
    cfgs = {n: variant_config(exp, s.sweep["variants"][n]) for n in lap}
    gauss = sorted(
        (c.schedule.alpha_per_n, n)
        for n, c in cfgs.items()
        if c.prior.kind == "gaussian" and c.schedule.alpha_per_n in PAPER_ALPHAS
    )
    if len(gauss) >= 2:
        ms = [med[n][0] for _, n in gauss]
        if len(set(ms)) == 1:
            verdict = " (no difference: differs)"
        elif all(b >= a for a, b in zip(ms, ms[1:], strict=False)):
            verdict = " (agrees)"
        else:
            verdict = " (not monotone: differs)"
        claims.append(
            "larger alpha converges more slowly: median first solve by alpha/n "
            + ", ".join(f"{a:g}: {_fmt(med[n][0])}" for a, n in gauss)
            + verdict
        )
    return lines, claims


def reacher_section(sweeps: list[Sweep]) -> tuple[list[str], list[str]]:
    """Panel (c): ``(REPORT.md lines, our claims)``: every agent's return and regret at the same data."""
    oracle, agents = oracle_level(sweeps), agent_returns(sweeps)
    lines = ["### (c) Reacher", ""]
    if oracle is not None:
        lines += [
            f"iCEM oracle in the true dynamics: return {oracle[0]:.3f} ± {oracle[1]:.3f} (mean over seeds of",
            f"the per-seed mean over episodes); random policy {oracle[2]:.3f}.",
            "Regret = oracle level - return.",
            "",
        ]
    same = same_state_regret(sweeps)
    short = min((r.shape[1] for r in agents.values()), default=0)  # the least data of any agent
    ks = max(1, short // 10)
    rows, equal = [], {}
    for label, r in agents.items():
        k = max(1, r.shape[1] // 10)
        first, last = mean_se(r[:, :k].mean(1)), mean_se(r[:, -k:].mean(1))
        equal[label] = mean_se(r[:, short - ks : short].mean(1))  # the same episodes for every agent
        reg = (oracle[0] - last[0]) if oracle else float("nan")
        own = mean_se(same[label][:, -k:].mean(1)) if label in same else (float("nan"), float("nan"))
        row = [label, r.shape[0], r.shape[1], float(first[0]), float(last[0]), float(last[1]), reg]
        rows.append(row + [float(own[0]), float(own[1]), float(equal[label][0]), float(equal[label][1])])
    if rows:
        lines += md_table(
            [
                "agent",
                "seeds",
                "episodes",
                "return, first 10%",
                "return, last 10%",
                "s.e.",
                "regret, last 10%",
                "same-state regret, last 10%",
                "s.e.",
                f"return, episodes {short - ks + 1}-{short}",
                "s.e.",
            ],
            rows,
        )
        lines += [
            "Same-state regret: the oracle's return on each seed-episode's own initial state minus the",
            "agent's (n/a where the oracle sweep has fewer seeds or episodes than the agent, and for TD3 and",
            "PPO, whose thousands of episodes the oracle does not run).",
            f"Episodes {short - ks + 1}-{short}: the last tenth of the shortest agent's run, the same data",
            "(env steps) for every agent.",
            "",
        ]
    else:
        lines += ["No Reacher agent results (LaPSRL, TD3, PPO) yet.", ""]
    claims = []
    if rows:
        if oracle is not None:  # the regret: the oracle's mean return minus the agent's
            head, col, sign = "ours, lowest final regret first: ", 6, 1.0
        else:  # no oracle level: the final returns
            head, col, sign = "ours, highest final return first: ", 4, -1.0
        ranked = sorted(rows, key=lambda r: (not np.isfinite(r[col]), sign * r[col]))  # non-finite last
        claims.append(head + "; ".join(f"{r[0]} {_fmt(r[col])} after {r[2]} episodes" for r in ranked))
        claims += _reacher_verdict(equal, {label: e for label, e, *_ in agent_variants(sweeps)}, short, ks)
    return lines, claims


def _reacher_verdict(equal: dict, kinds: dict[str, str], short: int, ks: int) -> list[str]:
    """The paper's claim that TD3 and PPO learn less in the same time, judged at the same data: the best
    LaPSRL variant's return over the shortest run's last tenth against each baseline's over the same
    episodes, "agrees" if it is higher by more than 2 combined standard errors; with several LaPSRL
    variants, then each of them (best first), "agrees" if it is so against every baseline."""
    lap = [k for k, e in kinds.items() if e == "reacher"]
    others = [k for k, e in kinds.items() if e != "reacher"]
    if not lap or not others:
        return []
    lap.sort(key=lambda k: -equal[k][0])

    def z(k, o):
        return _z(equal[k][0], equal[k][1], equal[o][0], equal[o][1])

    best = lap[0]
    parts = [f"{o} {_fmt(equal[o][0])} ({z(best, o):+.1f} s.e.: {_word(z(best, o))})" for o in others]
    out = [
        f"at the same data (episodes {short - ks + 1}-{short}): {best} returns {_fmt(equal[best][0])}; "
        + "; ".join(parts)
    ]
    if len(lap) > 1:
        each = [
            f"{k} {_fmt(equal[k][0])} ("
            + ", ".join(f"{o} {z(k, o):+.1f} s.e." for o in others)
            + f": {'agrees' if all(z(k, o) > 2 for o in others) else 'differs'})"
            for k in lap
        ]
        out.append("each LaPSRL variant at the same data: " + "; ".join(each))
    return out


def _word(z: float) -> str:
    """The verdict on a claim that one return is higher: "agrees" beyond 2 combined standard errors."""
    return "agrees" if z > 2 else "differs"
