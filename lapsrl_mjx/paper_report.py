"""The paper's Fig. 1 from several sweeps' results: one figure of three panels and one ``REPORT.md``.

``lapsrl-mjx report DIR...`` (several sweep folders, or the folder of ``lapsrl-mjx reproduce``) calls
:func:`make`. The sweeps and their panels come from ``sweeps/paper.toml`` (``reproduce.load_plan``):

* (a) bandit: cumulative expected regret against pulls, every variant of the ``bandit`` sweep;
* (b) Cartpole: the fraction of runs that have solved the task by each episode;
* (c) Reacher: average regret per episode, ``oracle level - return``, for every variant of the
  ``agents`` sweeps (LaPSRL, TD3, PPO), with the iCEM oracle's level (``role = "oracle"``) at 0 and the
  random policy's level; without an oracle the panel shows returns.

Curves are the mean over seeds with a band of one standard error. A sweep of the plan that has no results
is listed as missing in the report and in its panel; nothing fails.

Contract for the Reacher agents' results (LaPSRL, TD3, PPO): ``metrics.npz`` holds ``return``, the
undiscounted return of every finished episode, as ``[seeds, episodes]``. An agent that logs a fixed-size
array per iteration may instead write ``return`` as ``[seeds, iterations, K]`` with ``return_count``
``[seeds, iterations]`` (how many of the K slots of each iteration hold a finished episode):
:func:`episode_returns` then flattens it in order and cuts every seed to the shortest seed's count.

Beyond the paper: a fitted regret exponent for the bandit (:func:`fit_exponent`), the sampler's gradient
evaluations per episode against the paper's gradient-complexity bound (:func:`gradient_bound`) and, where
the experiment records it, a sampler-accuracy diagnostic against the exact posterior (``posterior_z2``).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

# Parameter dimension d of the posterior per experiment (bandit: the two arm means; Cartpole: A 4x4, B 4x1).
DIMENSIONS = {"bandit": 2, "cartpole": 20}
FIGURE = "paper_fig1"
PAPER_ALPHAS = (100.0, 1000.0, 10000.0)  # Cartpole: the paper's alpha / n
PPO_LEVEL_FACTOR = (
    3  # an agent with 3x the episodes of the others is drawn as its final level (the paper's PPO)
)


# ----------------------------------------------------------------------------------------- reading


def find_sweeps(dirs: list[Path]) -> dict[str, Path]:
    """``{sweep name: folder}`` of every folder in ``dirs`` holding ``sweep.json``, or of its subfolders."""
    found = {}
    for d in map(Path, dirs):
        if not d.is_dir():
            raise FileNotFoundError(f"{d}: no such folder")
        cands = (
            [d]
            if (d / "sweep.json").exists()
            else sorted(p for p in d.iterdir() if (p / "sweep.json").exists())
        )
        for c in cands:
            found.setdefault(json.loads((c / "sweep.json").read_text())["name"], c)
    return found


def _read(folder: Path) -> tuple[dict, dict, dict]:
    from lapsrl_mjx import results

    return results.read(folder)


def _config(exp, values: dict):
    names = {f.name for f in dataclasses.fields(exp.config)}
    return exp.config(
        **{k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items() if k in names}
    )


def episode_returns(metrics: dict[str, np.ndarray]) -> np.ndarray:
    """Per-episode returns ``[seeds, episodes]`` (see the module docstring for the layouts); the TD3/PPO
    iterations' ``episode_return`` / ``episode_done`` go through ``reacher_rl.per_episode``."""
    if "return" not in metrics and "episode_return" in metrics and "episode_done" in metrics:
        from lapsrl_mjx.experiments import reacher_rl

        return reacher_rl.per_episode(metrics).astype(np.float64)
    if "return" not in metrics:
        raise KeyError("a Reacher agent's metrics.npz must hold 'return' ([seeds, episodes])")
    r = np.asarray(metrics["return"], np.float64)
    if r.ndim == 2:
        return r
    if r.ndim == 3 and "return_count" in metrics:
        count = np.asarray(metrics["return_count"]).astype(int)
        rows = [
            np.concatenate([r[s, i, : count[s, i]] for i in range(r.shape[1])]) for s in range(r.shape[0])
        ]
        n = min(len(x) for x in rows)
        return np.stack([x[:n] for x in rows])
    raise ValueError(
        f"'return' has shape {r.shape}: expected [seeds, episodes], "
        "or [seeds, iterations, K] with 'return_count'"
    )


def mean_se(values: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean over ``axis`` and its standard error (zero for one seed)."""
    v = np.asarray(values, np.float64)
    m = v.mean(axis)
    if v.shape[axis] < 2:
        return m, np.zeros_like(m)
    return m, v.std(axis, ddof=1) / np.sqrt(v.shape[axis])


# ----------------------------------------------------------------------------------- beyond the paper


def fit_exponent(
    T: np.ndarray, cum_regret: np.ndarray, *, start_fraction: float = 0.1, boot: int = 1000, seed: int = 0
) -> dict[str, float]:
    """Fit ``log R(T) = a + b log T`` to the seed-mean cumulative regret, ``T >= start_fraction * T_max``.

    The confidence interval is the 2.5-97.5 percentile of ``b`` over a bootstrap over seeds (resample the
    seeds, average, refit). Points where the mean regret is 0 are left out of the fit.

    Args:
        T: ``[points]`` horizon (pulls) at each point.
        cum_regret: ``[seeds, points]`` cumulative regret.
        start_fraction: the fit uses ``T >= start_fraction * max(T)`` (the early transient left out).
        boot: bootstrap resamples.
        seed: bootstrap RNG seed.

    Returns:
        ``{"b", "lo", "hi", "a", "points"}``; ``b`` is ``nan`` with fewer than 3 usable points.
    """
    T = np.asarray(T, np.float64)
    R = np.asarray(cum_regret, np.float64)
    keep = T >= start_fraction * T.max()

    def slope(mean):
        ok = keep & (mean > 0)
        if ok.sum() < 3:
            return np.nan, np.nan, int(ok.sum())
        b, a = np.polyfit(np.log(T[ok]), np.log(mean[ok]), 1)
        return b, a, int(ok.sum())

    b, a, points = slope(R.mean(0))
    rng = np.random.default_rng(seed)
    s = R.shape[0]
    bs = np.array([slope(R[rng.integers(0, s, s)].mean(0))[0] for _ in range(boot if s > 1 else 0)])
    bs = bs[np.isfinite(bs)]
    lo, hi = np.percentile(bs, [2.5, 97.5]) if bs.size else (np.nan, np.nan)
    return {"b": float(b), "lo": float(lo), "hi": float(hi), "a": float(a), "points": points}


def gradient_bound(n: np.ndarray, cfg: dict, d: int, episode: np.ndarray) -> np.ndarray:
    """The paper's gradient complexity of one SARAH-LD sample (Theorem "Corollary 2.1 of Kinoshita and
    Suzuki" in the appendix, which its Corollary ``corr:sample_complexity`` instantiates with gamma = n),
    without the constants and log factors its O-tilde hides::

        G(n) = (n + d sqrt(n) / eps) * gamma^2 L^2 / alpha^2,   gamma = n, alpha = alpha_per_n * n

    with the sweep's ``L`` (``alpha / n`` for ``"alpha/n"``, so that the last factor is 1) and ``eps``
    (Algorithm 2's ``g / (l Delta_max^2)`` for ``"algorithm2"``).
    """
    n = np.asarray(n, np.float64)
    alpha = cfg.get("alpha_per_n", 1.0) * n
    L = cfg.get("L", "alpha/n")
    L = alpha / np.maximum(n, 1.0) if isinstance(L, str) else np.full_like(n, float(L))
    eps = cfg.get("eps", "algorithm2")
    if isinstance(eps, str):
        eps = cfg.get("g", 1.0) / (np.asarray(episode, np.float64) * cfg.get("delta_max", 1.0) ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (n + d * np.sqrt(n) / eps) * (n * L / alpha) ** 2


def _data_counts(experiment: str, metrics: dict, cfg: dict) -> np.ndarray:
    """Data points the sample of each episode conditioned on, ``[seeds, episodes]``."""
    if "num_data" in metrics:
        return np.asarray(metrics["num_data"], np.float64)
    if experiment == "bandit":
        s, e = metrics["regret"].shape
        return np.broadcast_to(np.arange(e, dtype=np.float64) * cfg["pulls_per_episode"], (s, e))
    raise KeyError("no 'num_data' metric")


# ------------------------------------------------------------------------------------------ report


@dataclasses.dataclass
class Sweep:
    entry: object  # reproduce.Entry
    folder: Path | None
    sweep: dict | None = None
    metrics: dict | None = None
    summaries: dict | None = None


def _load(plan, found: dict[str, Path]) -> list[Sweep]:
    out = []
    for e in plan:
        folder = found.get(e.name)
        if folder is None:
            out.append(Sweep(e, None))
            continue
        sweep, metrics, summaries = _read(folder)
        out.append(Sweep(e, folder, sweep, metrics, summaries) if metrics else Sweep(e, None))
    return out


def unfinished(s: Sweep) -> list[str]:
    """The variants of a present sweep that are not complete: ``"V: N of E episodes"`` for one a time limit
    stopped, ``"V: not run"`` for one without results (only those the plan entry asks for)."""
    if not s.sweep:
        return []
    wanted = list(s.entry.variants or s.sweep["variants"])
    out = []
    for name in wanted:
        summary = (s.summaries or {}).get(name)
        if summary is None:
            out.append(f"{name}: not run")
            continue
        total = summary.get("episodes")
        done = summary.get("episodes_done", total)
        if total is not None and done < total:
            out.append(f"{name}: {done} of {total} episodes")
    return out


def _curves(s: Sweep):
    """``{variant: (x, values [seeds, points], xlabel, ylabel)}`` of panel (a) or (b)."""
    from lapsrl_mjx import experiments

    exp = experiments.get(s.sweep["experiment"])
    out = {}
    for name, m in s.metrics.items():
        p = exp.panels(m, _config(exp, s.sweep["variants"][name]))[0]
        out[name] = (p.x, p.values, p.xlabel, p.ylabel)
    return out


def _oracle_metrics(sweeps: list[Sweep]) -> dict | None:
    """The metrics of the Reacher oracle sweep's first variant, or ``None``."""
    for s in sweeps:
        if s.entry.panel == "reacher" and s.entry.role == "oracle" and s.metrics:
            return next(iter(s.metrics.values()))
    return None


def _oracle_level(sweeps: list[Sweep]):
    """``(level, s.e., random level)`` of the oracle sweep's first variant (mean over seeds of the
    per-seed mean return), or ``None``."""
    m = _oracle_metrics(sweeps)
    if m is None:
        return None
    mean, se = mean_se(np.asarray(m["return"], np.float64).mean(1))
    rnd = float(np.mean(m["random_return"])) if "random_return" in m else float("nan")
    return float(mean), float(se), rnd


def _agent_variants(sweeps: list[Sweep]):
    """``(label, experiment, metrics)`` of every Reacher agent variant present, in plan order."""
    for s in sweeps:
        if s.entry.panel == "reacher" and s.entry.role == "agents" and s.metrics:
            for name, m in s.metrics.items():
                label = (
                    f"{s.entry.label or s.entry.name}: {name}"
                    if len(s.metrics) > 1
                    else (s.entry.label or name)
                )
                yield label, s.sweep["experiment"], m


def _agents(sweeps: list[Sweep]) -> dict[str, np.ndarray]:
    """``{label: returns [seeds, episodes]}`` of every Reacher agent variant present."""
    return {label: episode_returns(m) for label, _, m in _agent_variants(sweeps)}


def _same_state_regret(sweeps: list[Sweep]) -> dict[str, np.ndarray]:
    """``{label: regret [seeds, episodes]}`` against the oracle on each seed-episode's own initial state,
    for the Reacher agents that record their initial states (LaPSRL) when the oracle sweep ran the same
    seeds and at least as many episodes (``experiments.reacher.regret_vs_oracle``; other initial states
    than the agent's, e.g. another base seed, leave the agent out)."""
    from lapsrl_mjx.experiments.reacher import regret_vs_oracle

    oracle = _oracle_metrics(sweeps)
    out: dict[str, np.ndarray] = {}
    if oracle is None or "init_qpos" not in oracle:
        return out
    for label, _, m in _agent_variants(sweeps):
        if "init_qpos" not in m or m["return"].ndim != 2:
            continue
        try:
            out[label] = regret_vs_oracle(m, oracle)
        except ValueError:  # too few oracle seeds or episodes, or other initial states
            continue
    return out


def _draw(sweeps: list[Sweep], folder: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15.5, 4.2))
    titles = {"bandit": "(a) Gaussian bandit", "cartpole": "(b) Cartpole", "reacher": "(c) Reacher"}
    for ax, panel in zip(axes[:2], ("bandit", "cartpole"), strict=True):
        present = [s for s in sweeps if s.entry.panel == panel and s.metrics]
        ax.set_title(titles[panel])
        if not present:
            ax.text(
                0.5,
                0.5,
                f"no results ({panel} sweep missing)",
                ha="center",
                va="center",
                transform=ax.transAxes,
            )
            continue
        for s in present:
            curves = _curves(s)
            for name, (x, v, _, _) in curves.items():
                mean, se = mean_se(v)
                line = ax.plot(x, mean, label=name)[0]
                ax.fill_between(x, mean - se, mean + se, color=line.get_color(), alpha=0.25, linewidth=0)
        ax.set_xlabel(next(iter(curves.values()))[2])
        ax.set_ylabel(next(iter(curves.values()))[3])
        ax.legend(fontsize=7)
    ax = axes[2]
    ax.set_title(titles["reacher"])
    oracle, agents = _oracle_level(sweeps), _agents(sweeps)
    level = oracle[0] if oracle else None
    lengths = [r.shape[1] for r in agents.values()]
    short = min(lengths) if lengths else 0
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]  # one colour per agent, curve or level
    for i, (label, r) in enumerate(agents.items()):
        color = cycle[i % len(cycle)]
        y = (level - r) if level is not None else r
        if short and r.shape[1] >= PPO_LEVEL_FACTOR * short and r.shape[1] > short:
            tail = y[:, -max(1, r.shape[1] // 10) :].mean(1)
            tag = f"{label} after {r.shape[1]} episodes"
            ax.axhline(tail.mean(), color=color, ls="-.", lw=1.2, label=tag)
            continue
        mean, se = mean_se(y)
        x = np.arange(1, y.shape[1] + 1)
        ax.plot(x, mean, color=color, label=label)
        ax.fill_between(x, mean - se, mean + se, color=color, alpha=0.25, linewidth=0)
    if oracle is not None:
        ax.axhspan(-oracle[1], oracle[1], color="k", alpha=0.15, linewidth=0)
        ax.axhline(0.0, color="k", lw=1, label=f"iCEM oracle (return {oracle[0]:.2f})")
        if np.isfinite(oracle[2]):
            ax.axhline(oracle[0] - oracle[2], color="gray", ls="--", lw=1, label="random policy")
        ax.set_ylabel("average regret per episode (oracle - return)")
    else:
        ax.set_ylabel("episode return")
    missing = [s.entry.name for s in sweeps if s.entry.panel == "reacher" and not s.metrics]
    if missing:
        ax.text(0.02, 0.5, "missing: " + ", ".join(missing), transform=ax.transAxes, fontsize=8, color="gray")
    ax.set_xlabel("episode")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    for a in axes:
        a.grid(alpha=0.3)
    seeds = sorted({s.sweep["seeds"] for s in sweeps if s.sweep})
    fig.suptitle(
        f"Fig. 1 reproduced: mean over {'/'.join(map(str, seeds)) or '?'} seeds, bands = ±1 standard error",
        fontsize=10,
    )
    fig.tight_layout()
    from lapsrl_mjx import report

    return report.save_figure(fig, folder / FIGURE)


def _fmt(v) -> str:
    if isinstance(v, float):
        if not np.isfinite(v):
            return "n/a"
        return f"{v:.3g}" if (abs(v) >= 1e5 or 0 < abs(v) < 1e-3) else f"{v:.3f}"
    return str(v)


def _table(header: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    out += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return out + [""]


def _z(a: float, sa: float, b: float, sb: float) -> float:
    den = np.hypot(sa, sb)
    return float((a - b) / den) if den > 0 else float("nan")


def _bandit_section(s: Sweep) -> list[str]:
    curves = _curves(s)
    rows, fits = [], {}
    for name, (x, v, _, _) in curves.items():
        fit = fit_exponent(x, v)
        fits[name] = fit
        m, se = mean_se(v[:, -1])
        ge = float(np.mean(s.metrics[name]["grad_evals"]))
        rows.append([name, float(m), float(se), fit["b"], f"[{_fmt(fit['lo'])}, {_fmt(fit['hi'])}]", ge])
    T = int(next(iter(curves.values()))[0][-1])
    lines = [f"### (a) Gaussian bandit (`{s.folder}`)", ""]
    lines += _table(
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


def _cartpole_section(s: Sweep) -> tuple[list[str], list[str]]:
    from lapsrl_mjx import experiments

    exp = experiments.get("cartpole")
    rows, med = [], {}
    for name, m in s.metrics.items():
        sm = exp.summary(m, _config(exp, s.sweep["variants"][name]))
        cum = np.maximum.accumulate(m["solved"].astype(np.float64), axis=1)[:, -1]
        cm, cse = mean_se(cum)
        med[name] = (sm["episodes to first solve (median)"], sm["ever solved (share)"])
        rows.append(
            [
                name,
                "-"
                if s.sweep["variants"][name].get("agent") == "psrl"
                else s.sweep["variants"][name]["alpha_per_n"],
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
    lines += _table(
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
    gauss = sorted(
        (s.sweep["variants"][n]["alpha_per_n"], n)
        for n in lap
        if s.sweep["variants"][n].get("prior") == "gaussian"
        and s.sweep["variants"][n]["alpha_per_n"] in PAPER_ALPHAS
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


def _reacher_section(sweeps: list[Sweep]) -> tuple[list[str], list[str]]:
    oracle, agents = _oracle_level(sweeps), _agents(sweeps)
    lines = ["### (c) Reacher", ""]
    if oracle is not None:
        lines += [
            f"iCEM oracle in the true dynamics: return {oracle[0]:.3f} ± {oracle[1]:.3f} (mean over seeds of",
            f"the per-seed mean over episodes); random policy {oracle[2]:.3f}.",
            "Regret = oracle level - return.",
            "",
        ]
    same = _same_state_regret(sweeps)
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
        lines += _table(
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
        if oracle is not None:
            best = min(rows, key=lambda r: r[6] if np.isfinite(r[6]) else -r[4])
            head, col = "ours, lowest final regret: ", 6
        else:  # no oracle level: the final returns
            best, head, col = max(rows, key=lambda r: r[4]), "ours, highest final return: ", 4
        claims.append(
            head + f"{best[0]}; " + "; ".join(f"{r[0]} {_fmt(r[col])} after {r[2]} episodes" for r in rows)
        )
        claims += _reacher_verdict(equal, {label: e for label, e, _ in _agent_variants(sweeps)}, short, ks)
    return lines, claims


def _reacher_verdict(equal: dict, kinds: dict[str, str], short: int, ks: int) -> list[str]:
    """The paper's claim that TD3 and PPO learn less in the same time, judged at the same data: the best
    LaPSRL variant's return over the shortest run's last tenth against each baseline's over the same
    episodes, "agrees" if it is higher by more than 2 combined standard errors."""
    lap = [k for k, e in kinds.items() if e == "reacher"]
    others = [k for k, e in kinds.items() if e != "reacher"]
    if not lap or not others:
        return []
    best = max(lap, key=lambda k: equal[k][0])
    parts = []
    for o in others:
        z = _z(equal[best][0], equal[best][1], equal[o][0], equal[o][1])
        word = "agrees" if z > 2 else "differs"
        parts.append(f"{o} {_fmt(equal[o][0])} ({z:+.1f} s.e.: {word})")
    return [
        f"at the same data (episodes {short - ks + 1}-{short}): {best} returns {_fmt(equal[best][0])}; "
        + "; ".join(parts)
    ]


def _gradient_section(sweeps: list[Sweep]) -> list[str]:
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
    for s in sweeps:
        if not s.metrics or s.sweep["experiment"] not in DIMENSIONS:
            continue
        d = DIMENSIONS[s.sweep["experiment"]]
        for name, m in s.metrics.items():
            cfg = s.sweep["variants"][name]
            if cfg.get("agent") != "lapsrl" or "grad_evals" not in m:
                continue
            n = _data_counts(s.sweep["experiment"], m, cfg)
            ep = np.arange(1, n.shape[1] + 1)
            meas = np.asarray(m["grad_evals"], np.float64).mean(0)
            nm = n.mean(0)
            bound = gradient_bound(nm, cfg, d, ep)
            ok = (nm > 0) & (meas > 0) & np.isfinite(bound) & (bound > 0)
            if ok.sum() < 2:
                continue
            last = np.flatnonzero(ok)[-1]
            sm = np.polyfit(np.log(nm[ok]), np.log(meas[ok]), 1)[0]
            sb = np.polyfit(np.log(nm[ok]), np.log(bound[ok]), 1)[0]
            rows.append(
                [
                    f"{s.entry.name}/{name}",
                    float(nm[last]),
                    float(meas[last]),
                    float(bound[last]),
                    float(meas[last] / bound[last]),
                    float(sm),
                    float(sb),
                    float(np.mean(m["capped"])) if "capped" in m else float("nan"),
                ]
            )
    if not rows:
        return lines + [
            "No bandit or Cartpole LaPSRL variant with `grad_evals` present (the Reacher's sampler runs",
            "the paper's fixed number of steps every sampling, `fixed_steps`, not the schedule's count).",
            "",
        ]
    return lines + _table(
        [
            "variant",
            "n (last episode)",
            "measured",
            "bound G(n)",
            "measured / bound",
            "slope measured",
            "slope bound",
            "cap bound (share)",
        ],
        rows,
    )


def _accuracy_section(sweeps: list[Sweep]) -> list[str]:
    lines = ["### Sampler accuracy against the exact posterior", ""]
    rows = []
    for s in sweeps:
        if not s.metrics or s.sweep["experiment"] not in DIMENSIONS:
            continue
        d = DIMENSIONS[s.sweep["experiment"]]
        for name, m in s.metrics.items():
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
            + _table(["variant", "d", "episodes E", "1", "E/4 + 1", "E/2 + 1", "E"], rows)
        )
    return lines + [
        "No variant of these sweeps recorded `posterior_z2` (only Gaussian-prior bandit and Cartpole",
        "variants do: the squared Mahalanobis distance of the played sample from the exact conjugate",
        "posterior given the same data; mean d for exact draws).",
        "",
    ]


def _settings(s: Sweep) -> list[str]:
    variants = s.sweep["variants"]
    keys = sorted({k for v in variants.values() for k in v})
    shared = {
        k: variants[next(iter(variants))].get(k)
        for k in keys
        if len({json.dumps(v.get(k)) for v in variants.values()}) == 1
    }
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
        lines.append(
            f"- `{name}`: "
            + (", ".join(f"`{k} = {json.dumps(x)}`" for k, x in diff.items()) or "(shared only)")
        )
    return lines + [""]


def _wall_times(sweeps: list[Sweep], ledgers: list[dict]) -> list[str]:
    calls = {}
    for led in ledgers:
        for name, rec in led.get("sweeps", {}).items():
            calls.setdefault(name, []).extend(rec.get("calls", []))
    rows = []
    for s in sweeps:
        if not s.summaries:
            continue
        var = "; ".join(
            f"{n} {v['wall_time_s']:.1f}"
            + (f" (from ep. {v['resumed_from']})" if v.get("resumed_from") else "")
            for n, v in s.summaries.items()
        )
        c = calls.get(s.entry.name, [])
        total = f"{sum(x.get('wall_time_s', 0.0) for x in c):.1f} over {len(c)} call(s)" if c else "n/a"
        # the chunk times every variant's checkpoints carried through all the calls that ran it (compile
        # and start-up left out), also those of calls made outside this folder's ledger
        chunks = sum(sum(v.get("chunk_times_s") or []) for v in s.summaries.values())
        rows.append([s.entry.name, total, chunks, float(s.sweep.get("wall_time_s") or float("nan")), var])
    head = ["sweep", "reproduce: wall time (s)", "chunks, all calls (s)", "last `run` (s)", "variants (s)"]
    return _table(head, rows)


def make(dirs, out: str | Path, plan_path: str | Path | None = None) -> list[Path]:
    """Draw the three-panel figure and write ``REPORT.md`` in ``out`` from the sweeps found in ``dirs``.

    Returns:
        The written paths (PNG, PDF, REPORT.md).
    """
    from lapsrl_mjx import reproduce

    dirs = [Path(d) for d in (dirs if isinstance(dirs, list | tuple) else [dirs])]
    plan = reproduce.load_plan(plan_path)
    found = find_sweeps(dirs)
    sweeps = _load(plan, found)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = _draw(sweeps, out)
    ledgers = [
        json.loads((d / reproduce.LEDGER).read_text()) for d in dirs if (d / reproduce.LEDGER).exists()
    ]
    missing = [s.entry for s in sweeps if not s.metrics]
    lines = ["# Fig. 1 of the paper, reproduced", ""]
    lines += [f"![Fig. 1]({FIGURE}.png) ([PDF]({FIGURE}.pdf))", ""]
    if any(led.get("quick") for led in ledgers):
        lines += [
            "**Quick settings** (`reproduce --quick`): a check of the pipeline, not the paper's figure.",
            "",
        ]
    short = {s.entry.name: unfinished(s) for s in sweeps if s.metrics}
    state = {n: "present, unfinished" if v else "present" for n, v in short.items()}
    lines += [
        "Sweeps: " + ", ".join(f"{s.entry.name} ({state.get(s.entry.name, 'MISSING')})" for s in sweeps),
        "",
    ]
    for e in missing:
        why = (
            "its sweep file does not exist yet" if not e.file.exists() else "no results in the given folders"
        )
        lines.append(f"- missing: **{e.name}** (`{e.file}`): {why}")
    for name, notes in short.items():
        if notes:
            lines.append(
                f"- unfinished: **{name}**: " + "; ".join(notes) + " (its tables and curves cover the "
                "episodes run; `lapsrl-mjx reproduce --resume` continues)"
            )
    lines += ["", "## Panels", ""]
    claims: dict[str, list[str]] = {}
    for s in sweeps:
        if s.metrics and s.entry.panel == "bandit":
            sec, claims["bandit"] = _bandit_section(s)
            lines += sec
        elif s.metrics and s.entry.panel == "cartpole":
            sec, claims["cartpole"] = _cartpole_section(s)
            lines += sec
    sec, claims["reacher"] = _reacher_section(sweeps)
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
    lines += _gradient_section(sweeps) + _accuracy_section(sweeps)
    lines += ["## Settings of every variant", ""]
    for s in sweeps:
        if s.sweep:
            lines += _settings(s)
    lines += ["## Machine, versions and wall time", ""]
    first = next((next(iter(s.summaries.values())) for s in sweeps if s.summaries), None)
    for s in sweeps:
        if s.summaries:
            d = next(iter(s.summaries.values()))["device"]
            lines.append(
                f"- {s.entry.name}: {d['device_count']} x {d['device_kind']} ({d['platform']}), "
                f"host {d['host']}"
            )
    if first:
        lines += ["", "Versions: " + ", ".join(f"{k} {v}" for k, v in first["versions"].items()), ""]
    lines += _wall_times(sweeps, ledgers)
    md = out / "REPORT.md"
    md.write_text("\n".join(lines) + "\n")
    return written + [md]
