"""REPORT.md's bandit and Cartpole sections: a table per panel and our claims."""

from __future__ import annotations

import numpy as np

from lapsrl_mjx.paper_report.data import PAPER_ALPHAS, Sweep, mean_se, panel_curves, variant_config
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
        ["variant", f"cumulative regret at T = {T}", "s.e.", "regret exponent b", "95% CI of b"]
        + ["grad evals / episode"],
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
            where = "below 0.5" if f["hi"] < 0.5 else "above 0.5"
            where = "contains 0.5" if f["lo"] <= 0.5 <= f["hi"] else where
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
        alpha = "-" if cfg.agent == "psrl" else cfg.schedule.alpha_per_n
        q = f"{_fmt(sm['episodes to first solve (q25)'])}-{_fmt(sm['episodes to first solve (q75)'])}"
        rows.append([name, alpha, float(cm), float(cse), sm["episodes to first solve (median)"], q])
        rows[-1] += [sm["solved at last episode"], sm["grad evals / episode"], sm["cap bound (share)"]]
    E = s.sweep["episodes"]
    lines = [f"### (b) Cartpole (`{s.folder}`)", ""]
    lines += md_table(
        ["variant", "alpha / n", f"have solved by episode {E}", "s.e.", "first solve (median)"]
        + ["q25-q75", f"solved in episode {E}", "grad evals / episode", "cap bound"],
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
