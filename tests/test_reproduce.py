"""``lapsrl-mjx reproduce`` end to end (smallest settings), the multi-sweep report of a folder with missing
sweeps, the Reacher agents' ``return`` contract, and the regret-exponent fit."""

import dataclasses
import json
import shutil

import numpy as np
import pytest
from conftest import ROOT, run_cli

from lapsrl_mjx import paper_report, results, store
from lapsrl_mjx.settings import build


@pytest.mark.parametrize("exponent", [0.35, 0.6])
def test_regret_exponent_fit_recovers_a_known_exponent(exponent):
    rng = np.random.default_rng(1)
    T = np.arange(1, 101) * 20.0
    scale = rng.lognormal(0.0, 0.3, size=(40, 1))  # per-seed constant
    noise = np.exp(np.cumsum(rng.normal(0.0, 0.01, size=(40, T.size)), 1))  # slowly wandering factor
    curves = 2.0 * scale * T**exponent * noise
    fit = paper_report.fit_exponent(T, curves, boot=300)
    assert abs(fit["b"] - exponent) < 0.03, fit
    assert fit["lo"] < exponent < fit["hi"], fit
    assert fit["hi"] - fit["lo"] < 0.1, fit
    # a different exponent is outside the interval
    assert not (fit["lo"] < exponent + 0.15 < fit["hi"])


def test_episode_returns_come_from_each_experiment_s_per_episode_view():
    r = np.arange(2 * 3 * 4, dtype=float).reshape(2, 3, 4)
    count = np.array([[2, 0, 1], [1, 3, 4]])
    # the TD3/PPO layout: iterations' episode_return with its episode_done mask, flattened in order and
    # cut to the shortest seed (seed 0 finished 3 episodes, seed 1 eight)
    done = np.arange(4)[None, None, :] < count[..., None]
    m = {"episode_return": r, "episode_done": done}
    for exp in ("reacher_td3", "reacher_ppo"):
        np.testing.assert_array_equal(paper_report.episode_returns(exp, m), [[0, 1, 8], [12, 16, 17]])
    # the LaPSRL Reacher's unit is the episode: its return is the view
    ret = np.arange(6.0).reshape(2, 3)
    np.testing.assert_array_equal(paper_report.episode_returns("reacher", {"return": ret}), ret)
    with pytest.raises(KeyError, match="no 'return'"):
        paper_report.episode_returns("reacher", {"return": r})


def _summary(name, wall):
    return {
        "wall_time_s": wall,
        "resumed_from": 0,
        "chunk_times_s": [0.25, 0.5],
        "device": {"device_count": 1, "device_kind": "cpu", "platform": "cpu", "host": "test"},
        "versions": results.versions(),
        "variant": name,
    }


def _write_sweep(root, name, experiment, variants: dict, metrics: dict, episodes: int, seeds: int):
    d = root / name
    for v, m in metrics.items():
        store.write_variant(d / v, m, _summary(v, 1.5))
    record = {
        "name": name,
        "path": f"sweeps/{name}.toml",
        "experiment": experiment,
        "seeds": seeds,
        "episodes": episodes,
        "chunk": episodes,
        "seed": 0,
        "variants": variants,
        "wall_time_s": 3.0,
    }
    store.write_json(d / "sweep.json", record)


def test_report_of_a_folder_with_missing_sweeps_names_them(tmp_path):
    from lapsrl_mjx.experiments import bandit

    rng = np.random.default_rng(0)
    S, E = 5, 30
    cfgs = {
        "psrl": dataclasses.asdict(build(bandit.Config, agent="psrl", episodes=E)),
        "lapsrl_gaussian": dataclasses.asdict(build(bandit.Config, agent="lapsrl", episodes=E, eps=1.0)),
    }
    bm = {
        v: {
            "regret": (rng.random((S, E)) < 0.2) * 2.0,
            "grad_evals": np.full((S, E), 0 if v == "psrl" else 1000, np.int32),
            "capped": np.zeros((S, E), bool),
        }
        for v in cfgs
    }
    _write_sweep(tmp_path, "bandit", "bandit", cfgs, bm, E, S)
    oracle = {"icem": {"return": rng.normal(-3.5, 0.2, (S, 2)), "random_return": rng.normal(-42, 1, (S, 2))}}
    _write_sweep(tmp_path, "reacher_oracle", "reacher_oracle", {"icem": {}}, oracle, 2, S)
    # TD3 in the fixed-size layout: 6 iterations x 2 slots, one finished episode per iteration
    td3 = {
        "td3": {
            "episode_return": rng.normal(-10, 1, (S, 6, 2)),
            "episode_done": np.arange(2) < np.ones((S, 6, 1)),
        }
    }
    # the TD3 sweep also lists a variant that has not run yet
    _write_sweep(tmp_path, "reacher_td3", "reacher_td3", {"td3": {"agent": "td3"}, "td3_b": {}}, td3, 6, S)
    # the oracle stopped by a time limit after 1 of its 2 episodes
    f = tmp_path / "reacher_oracle" / "icem" / "summary.json"
    store.write_json(f, json.loads(f.read_text()) | {"episodes": 2, "episodes_done": 1})

    # the Reacher sweep has one finished seed slice of one variant: still missing, with the slice named
    store.write_json(
        tmp_path / "reacher" / "paper_alpha_10000n.seeds_0_2" / "summary.json",
        {"episodes": 3, "episodes_done": 3},
    )
    proc = run_cli("report", tmp_path, check=True)
    md = (tmp_path / "REPORT.md").read_text()
    for missing in ("cartpole", "reacher", "reacher_ppo"):
        assert f"missing: **{missing}**" in md, md
    assert "seed slices so far: paper_alpha_10000n.seeds_0_2 (3 of 3 episodes)" in md, md
    assert "reacher_ppo.toml`): no results in the given folders" in md, md
    assert "missing: **bandit**" not in md and "missing: **reacher_td3**" not in md
    assert "bandit (present, unfinished)" in md and "reacher_oracle (present, unfinished)" in md, md
    assert "unfinished: **reacher_oracle**: icem: 1 of 2 episodes" in md, md
    assert "unfinished: **reacher_td3**: td3_b: not run" in md, md
    # sweeps/bandit.toml's third variant, which this folder's sweep.json does not list (it did not run)
    assert "unfinished: **bandit**: lapsrl_bimodal: not run" in md, md
    assert (tmp_path / "paper_fig1.png").stat().st_size > 0 and (tmp_path / "paper_fig1.pdf").exists()
    assert "| lapsrl_gaussian |" in md and "regret exponent b" in md
    td3_row = next(line for line in md.splitlines() if line.startswith("| TD3 |"))
    assert "| 5 | 6 |" in td3_row  # seeds, episodes after flattening
    assert "iCEM oracle in the true dynamics: return -3.5" in md
    # wall times: no ledger in this folder; the chunks of the bandit's two variants, 2 x (0.25 + 0.5) s
    assert "chunks, all calls (s)" in md
    assert next(line for line in md.splitlines() if line.startswith("| bandit | n/a |")).startswith(
        "| bandit | n/a | 1.5"
    ), md
    assert "REPORT.md" in proc.stderr


def machine_rows(md: str) -> list[list[str]]:
    """The cells of each row of REPORT.md's table of machines (under "## Machine, versions and wall time")."""
    lines = md.split("## Machine, versions and wall time")[1].strip().splitlines()
    assert lines[0].startswith("| sweep / variant | seeds | episodes | machine | platform | host |"), lines[0]
    rows = []
    for line in lines[2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def _entry(name, variants, quick):
    """One ``[[sweeps]]`` entry of a plan: the sweep file ``sweeps/<name>.toml``, its panel ``name``."""
    return f"""
[[sweeps]]
name = "{name}"
file = "{ROOT}/sweeps/{name}.toml"
panel = "{name}"
variants = {json.dumps(variants)}
quick = {json.dumps(quick)}
"""


def _plan(tmp_path):
    plan = tmp_path / "paper.toml"
    plan.write_text(
        _entry("bandit", ["psrl", "lapsrl_gaussian"], ["seeds=2", "episodes=4", "chunk=2", "max_steps=50"])
        + _entry("cartpole", ["lapsrl_n"], ["seeds=2", "episodes=2", "chunk=2", "max_steps=20", "horizon=30"])
        + """
[[sweeps]]
name = "reacher"
file = "reacher_not_written_yet.toml"
panel = "reacher"
role = "agents"
label = "LaPSRL"
"""
    )
    return plan


def test_quick_reproduction_end_to_end_resumes_and_reports(tmp_path):
    plan, out = _plan(tmp_path), tmp_path / "out"
    proc = run_cli("reproduce", "--quick", "--plan", plan, "--out", out, check=True)
    err = proc.stderr
    for name in ("bandit", "cartpole"):
        assert f"{name}: start:" in err and f"{name}: end:" in err, err
    assert "reacher: MISSING sweep file" in err, err
    assert (out / "paper_fig1.png").exists() and (out / "paper_fig1.pdf").exists()
    md = (out / "REPORT.md").read_text()
    assert "### (a) Gaussian bandit" in md and "### (b) Cartpole" in md and "missing: **reacher**" in md
    assert "| lapsrl_n | 1.000 |" in md  # the alpha = n variant, alpha / n column
    ledger = json.loads((out / "reproduce.json").read_text())
    assert ledger["quick"] and ledger["sweeps"]["bandit"]["status"] == "done"
    assert ledger["sweeps"]["reacher"]["status"] == "missing"
    with np.load(out / "cartpole" / "lapsrl_n" / "metrics.npz") as z:
        assert z["solved"].shape == (2, 2)

    # again without --resume: the checkpoints are there, so each sweep stops with a clear line
    proc = run_cli("reproduce", "--quick", "--plan", plan, "--out", out, "--no-report")
    assert proc.returncode == 1 and "pass --resume to continue" in proc.stderr, proc.stderr
    # a call cut off in the bandit's second variant (psrl finished): no sweep.json, no lapsrl_gaussian results
    (out / "bandit" / "sweep.json").unlink()
    shutil.rmtree(out / "bandit" / "lapsrl_gaussian")
    # and one cut off after cartpole's last variant, before its sweep.json, with the checkpoints deleted
    (out / "cartpole" / "sweep.json").unlink()
    shutil.rmtree(out / "checkpoints" / "cartpole")
    proc = run_cli("reproduce", "--quick", "--plan", plan, "--out", out, "--resume", check=True)
    assert "cartpole: already complete" in proc.stderr, proc.stderr
    assert "bandit: start: bandit, 1 variant(s)" in proc.stderr and "finished before: psrl" in proc.stderr
    record = json.loads((out / "bandit" / "sweep.json").read_text())
    assert list(record["variants"]) == ["psrl", "lapsrl_gaussian"]
    assert list(json.loads((out / "cartpole" / "sweep.json").read_text())["variants"]) == ["lapsrl_n"]
    assert "| lapsrl_gaussian |" in (out / "REPORT.md").read_text()
    ledger = json.loads((out / "reproduce.json").read_text())
    assert len(ledger["sweeps"]["bandit"]["calls"]) == 2 and len(ledger["sweeps"]["cartpole"]["calls"]) == 1


def test_reproduce_bad_override_is_one_line(tmp_path):
    proc = run_cli(
        "reproduce", "--quick", "--plan", _plan(tmp_path), "--out", tmp_path / "o", "--set", "pong:x=1"
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "no sweep 'pong'" in proc.stderr, proc.stderr


def test_time_limit_stops_a_sweep_skips_the_rest_and_resume_finishes(tmp_path, capsys):
    from lapsrl_mjx import reproduce

    plan = tmp_path / "paper.toml"
    plan.write_text(
        _entry("bandit", ["psrl"], ["seeds=2", "episodes=4", "chunk=2"])
        + _entry("cartpole", ["psrl"], ["seeds=2", "episodes=2", "chunk=2", "horizon=30"])
    )
    out = tmp_path / "out"
    kw = {"quick": True, "plan_path": plan, "report": False}
    # a clock at which the bandit starts with 1 ms left (so its run stops after its first chunk) and the
    # cartpole after the deadline
    ticks = iter([0.0, 9.999])
    clock = lambda: next(ticks, 11.0)  # noqa: E731
    assert reproduce.run(out, time_limit=10.0, clock=clock, **kw) == 3
    err = capsys.readouterr().err
    assert "bandit: stopped at the time limit" in err and "cartpole: not started (time limit)" in err, err
    ledger = json.loads((out / "reproduce.json").read_text())
    assert ledger["sweeps"]["bandit"]["status"] == "stopped (time limit)"
    assert ledger["sweeps"]["cartpole"]["status"] == "not started (time limit)"
    assert ledger["sweeps"]["bandit"]["calls"][0]["argv"][-2:] == ["--time-limit", "0.001"]
    partial = json.loads((out / "bandit" / "psrl" / "summary.json").read_text())
    assert partial["episodes_done"] == 2 and partial["episodes"] == 4
    # a partial result is not a finished one: --resume runs the bandit's last chunk, then the cartpole;
    # --prune then deletes the checkpoints of the finished variants
    assert any((out / "checkpoints" / "bandit" / "psrl").iterdir())
    assert reproduce.run(out, resume=True, prune=True, **kw) == 0
    err = capsys.readouterr().err
    assert "bandit: start:" in err and "bandit: end:" in err and "cartpole: end:" in err, err
    with np.load(out / "bandit" / "psrl" / "metrics.npz") as z:
        assert next(iter(z.values())).shape[:2] == (2, 4)
    ledger = json.loads((out / "reproduce.json").read_text())
    assert [c["status"] for c in ledger["sweeps"]["bandit"]["calls"]] == ["stopped (time limit)", "done"]
    assert not (out / "checkpoints" / "bandit" / "psrl").exists()
    assert not (out / "checkpoints" / "cartpole" / "psrl").exists()
    # a complete sweep that is skipped (as one --from brought in) loses a stale checkpoint too
    stale = out / "checkpoints" / "bandit" / "psrl" / "2"
    stale.mkdir(parents=True)
    assert reproduce.run(out, resume=True, **kw) == 0 and stale.exists()  # only with --prune
    assert reproduce.run(out, resume=True, prune=True, **kw) == 0
    assert "bandit: already complete" in capsys.readouterr().err
    assert not stale.parent.exists()


def test_report_names_each_variants_machine_where_a_sweeps_variants_ran_on_several(tmp_path):
    # a record filled by two machines: the bandit's PSRL on the CPU, its LaPSRL on a GPU of other versions
    from lapsrl_mjx import paper_report

    S, E = 3, 10
    zeros = np.zeros((S, E), np.int32)
    m = {"regret": np.ones((S, E)), "grad_evals": zeros, "capped": zeros.astype(bool)}
    _write_sweep(tmp_path, "bandit", "bandit", {"psrl": {}, "lapsrl": {}}, {"psrl": m, "lapsrl": m}, E, S)
    paper_report.make(tmp_path, tmp_path)
    md = (tmp_path / "REPORT.md").read_text()
    # the machines are a table: one row for a sweep whose variants all ran on one machine
    assert machine_rows(md) == [["bandit", "all", "all", "1 x cpu", "cpu", "test", "-", "-"]], md
    assert "Versions: python" in md, md
    f = tmp_path / "bandit" / "lapsrl" / "summary.json"
    gpu = {"device_count": 1, "device_kind": "NVIDIA H100", "platform": "gpu", "host": "vm"}
    s = json.loads(f.read_text())
    store.write_json(f, s | {"device": gpu, "versions": s["versions"] | {"jax": "9.9.9"}, "chunk": 5})
    paper_report.make(tmp_path, tmp_path)
    md = (tmp_path / "REPORT.md").read_text()
    # the GPU variant ran with `--set chunk=5`: its settings line says so, PSRL's (the sweep's chunk) does not
    lapsrl_line = next(line for line in md.splitlines() if line.startswith("- `lapsrl`:"))
    assert lapsrl_line.endswith("; ran in chunks of 5 episodes"), lapsrl_line
    assert "ran in chunks" not in next(line for line in md.splitlines() if line.startswith("- `psrl`:"))
    # a row a variant where they ran on different machines
    assert machine_rows(md) == [
        ["bandit/psrl", "all", "all", "1 x cpu", "cpu", "test", "-", "-"],
        ["bandit/lapsrl", "all", "all", "1 x NVIDIA H100", "gpu", "vm", "-", "-"],
    ], md
    assert md.count("jax 9.9.9") == 1, md


def test_reacher_panel_gives_every_agent_its_own_colour(tmp_path, monkeypatch):
    # LaPSRL as a curve over 10 episodes; TD3 and PPO, with 30x the episodes, as curves over log-spaced bins
    # on a log episode axis: three colours
    from lapsrl_mjx import paper_report, report

    rng = np.random.default_rng(1)
    S = 3
    lap = {"learns": {"return": rng.normal(-5, 1, (S, 10))}}
    _write_sweep(tmp_path, "reacher", "reacher", {"learns": {"agent": "lapsrl"}}, lap, 10, S)
    for name in ("reacher_td3", "reacher_ppo"):
        m = {
            "a": {
                "episode_return": rng.normal(-8, 1, (S, 300, 1)),
                "episode_done": np.ones((S, 300, 1), bool),
            }
        }
        _write_sweep(tmp_path, name, name, {"a": {"agent": name[8:]}}, m, 300, S)
    figs = []
    monkeypatch.setattr(report, "save_figure", lambda fig, stem: figs.append(fig) or [])
    paper_report.make(tmp_path, tmp_path)
    ax = figs[0].axes[2]
    lines = {line.get_label(): line.get_color() for line in ax.get_lines()}
    agents = [k for k in lines if k.startswith(("LaPSRL", "TD3", "PPO"))]
    assert len(agents) == 3 and any("TD3" in k and "(300 episodes)" in k for k in agents), lines
    assert len({lines[k] for k in agents}) == 3, lines
    assert ax.get_xscale() == "log"
    spans = {line.get_label(): line.get_xdata() for line in ax.get_lines()}
    lap = next(v for k, v in spans.items() if k.startswith("LaPSRL"))
    td3 = next(v for k, v in spans.items() if k.startswith("TD3"))
    assert list(lap) == list(range(1, 11)) and 30 < len(td3) <= 60 and td3[0] == 1 and 250 < td3[-1] <= 300


def test_log_binned_means_cover_every_episode_once():
    from lapsrl_mjx.paper_report.data import log_binned

    v = np.arange(2 * 1000, dtype=float).reshape(2, 1000)
    x, b = log_binned(v, bins=40)
    assert b.shape == (2, len(x)) and np.all(np.diff(x) > 0) and x[0] == 1.0
    # the bins partition the episodes: their means weighted by width give the whole mean back
    edges = np.unique(np.round(np.geomspace(1, 1001, 41)).astype(int))
    np.testing.assert_allclose((b * np.diff(edges)).sum(1) / 1000, v.mean(1))
    x_short, b_short = log_binned(v[:, :30], bins=40)  # short curves stay per episode
    assert list(x_short) == list(range(1, 31)) and np.array_equal(b_short, v[:, :30])


def _lapsrl_row(folder):
    """The cells of REPORT.md's LaPSRL row in the Reacher table, after `lapsrl-mjx report folder`."""
    run_cli("report", folder, check=True)
    lines = (folder / "REPORT.md").read_text().splitlines()
    row = next(line for line in lines if line.startswith("| LaPSRL |"))
    return [c.strip() for c in row.strip("|").split("|")]


def test_report_gives_lapsrl_the_same_state_regret(tmp_path):
    # the oracle ran the agent's initial states for more episodes: regret on each state, last 10% (episode 10)
    S, E = 4, 10
    qpos = np.arange(S * 12 * 4, dtype=float).reshape(S, 12, 4)
    qvel = -qpos
    agent_ret = np.full((S, E), -5.0)
    agent_ret[:, -1] = [-4.0, -6.0, -5.0, -5.0]
    oracle_ret = np.full((S, 12), -3.0)
    oracle_ret[:, E - 1] = [-3.0, -3.5, -2.5, -3.0]  # same-state regrets in episode 10: 1, 2.5, 2.5, 2
    lap = {"learns": {"return": agent_ret, "init_qpos": qpos[:, :E], "init_qvel": qvel[:, :E]}}
    _write_sweep(tmp_path, "reacher", "reacher", {"learns": {"agent": "lapsrl"}}, lap, E, S)
    oracle = {"icem": {"return": oracle_ret, "init_qpos": qpos, "init_qvel": qvel}}
    _write_sweep(tmp_path, "reacher_oracle", "reacher_oracle", {"icem": {}}, oracle, 12, S)
    cells = _lapsrl_row(tmp_path)
    assert float(cells[7]) == pytest.approx(2.0)  # mean of 1, 2.5, 2.5, 2
    assert float(cells[8]) == pytest.approx(np.std([1, 2.5, 2.5, 2], ddof=1) / 2, rel=1e-2)  # 3 digits
    # an oracle of other initial states (another base seed): no same-state regret, the rest of the row stays
    oracle["icem"]["init_qpos"] = qpos + 1.0
    _write_sweep(tmp_path, "reacher_oracle", "reacher_oracle", {"icem": {}}, oracle, 12, S)
    assert _lapsrl_row(tmp_path)[7] == "n/a"


def test_report_shows_a_variant_present_only_as_seed_slices(tmp_path):
    # seeds 2-3 and 6 of 8, each slice finished; a third slice overlapping the first and an unfinished one
    # are left out. The same-state regret pairs each row with the oracle's row of the same seed
    S, E = 8, 10
    qpos = np.arange(S * E * 4, dtype=float).reshape(S, E, 4)
    oracle_ret = np.full((S, E), -3.0)
    oracle_ret[:, -1] = -3.0 - np.arange(S)  # seed i's last episode: -3 - i
    oracle = {"icem": {"return": oracle_ret, "init_qpos": qpos, "init_qvel": -qpos}}
    _write_sweep(tmp_path, "reacher_oracle", "reacher_oracle", {"icem": {}}, oracle, E, S)

    def write_slice(a, b, done=E, variant="learns", group=None):
        m = {"return": np.full((b - a, E), -5.0), "init_qpos": qpos[a:b], "init_qvel": -qpos[a:b]}
        summary = {**_summary(variant, 1.0), "experiment": "reacher", "seeds": S, "episodes": E}
        summary.update(episodes_done=done, group=group)
        store.write_variant(tmp_path / "reacher" / f"{variant}.seeds_{a}_{b}", m, summary)

    write_slice(2, 4)
    write_slice(3, 5)  # overlaps seeds 2-3: left out
    write_slice(6, 7)
    write_slice(7, 8, done=E - 1)  # unfinished: left out
    for v in ("g1", "g2"):  # one program ran both variants on seeds 0-1
        write_slice(0, 2, variant=v, group=["g1", "g2"])
    run_cli("report", tmp_path, check=True)
    md = (tmp_path / "REPORT.md").read_text()
    # the wall-time table: a row a slice; the grouped slice once, its chunk times counted once
    walls = [line for line in md.splitlines() if line.startswith("| reacher (partial) |")]
    assert [c.split("|")[3:6] for c in walls] == [
        [" 0.750 ", " n/a ", " g1 + g2 (one program) (seeds 0-1 of 8, seed slice) "],
        [" 0.750 ", " n/a ", " learns (seeds 2-3 of 8, seed slice) "],
        [" 0.750 ", " n/a ", " learns (seeds 6 of 8, seed slice) "],
    ], walls
    row = next(line for line in md.splitlines() if line.startswith("| LaPSRL: learns (seeds 2-3, 6 of 8) |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:3] == ["3", "10"]  # three seeds, ten episodes
    # regret in episode 10 on seeds 2, 3, 6: (-3 - i) - (-5) = 0, -1, -4
    assert float(cells[7]) == pytest.approx(-5 / 3, abs=1e-3)  # printed to 3 decimals
    assert "no variant has every seed yet" in md and "panel (c) shows the finished ones" in md


def test_report_counts_a_program_of_whole_and_sliced_variants_once(tmp_path):
    # learns_sqrt_branch_4n merged from two slices, its seeds 2-3 run as one program with paper_alpha_10000n,
    # present only as that slice; the sweep file's two other variants have not run
    S, E = 4, 10
    whole, part = "learns_sqrt_branch_4n", "paper_alpha_10000n"
    cfg = {"likelihood_std": 0.5, "schedule": {"alpha_per_n": 4.0}}
    _write_sweep(
        tmp_path, "reacher", "reacher", {whole: cfg}, {whole: {"return": np.full((S, E), -4.0)}}, E, S
    )
    group = [whole, part]
    f = tmp_path / "reacher" / whole / "summary.json"
    slices_ = [{"seed_range": [0, 2], "chunk_time_s": 2.0}, {"seed_range": [2, 4], "chunk_time_s": 3.0}]
    slices_[1]["group"] = group
    store.write_json(
        f, json.loads(f.read_text()) | {"slices": slices_, "chunk_times_s": [1.0, 1.0, 1.5, 1.5]}
    )
    summary = {**_summary(part, 1.0), "experiment": "reacher", "seeds": S, "episodes": E, "episodes_done": E}
    summary |= {
        "group": group,
        "chunk_times_s": [1.5, 1.5],
        "config": {**cfg, "schedule": {"alpha_per_n": 1e4}},
    }
    store.write_variant(
        tmp_path / "reacher" / f"{part}.seeds_2_4", {"return": np.full((2, E), -11.0)}, summary
    )
    run_cli("report", tmp_path, check=True)
    md = (tmp_path / "REPORT.md").read_text()
    rows = {line.split("|")[1].strip(): line.split("|")[3:6] for line in md.splitlines() if "| n/a |" in line}
    # the sweep's row: only the slice its variant ran alone; the shared slice once, in its own row
    assert rows["reacher"][0].strip() == "2.000", rows
    assert rows["reacher (partial)"] == [
        " 3.000 ",
        " n/a ",
        f" {whole} + {part} (one program) (seeds 2-3 of 4, seed slice) ",
    ]
    assert f"({whole}'s seeds 2-3) is counted in that slice's row" in md, md
    # the sliced variant is named with its seeds, not as "not run"; the two others are
    assert f"- in seed slices: **reacher**: {part}: seeds 2-3 of 4 (" in md, md
    assert f"{part}: not run" not in md and "beyond_paper_fitted_std: not run" in md, md
    assert "reacher (present, unfinished)" in md
    # its settings are listed beside the whole variant's
    assert f"- `{part}`: `schedule.alpha_per_n = 10000.0` (seeds 2-3 of 4, seed slices)" in md, md
    assert f"- `{whole}`: `schedule.alpha_per_n = 4.0`" in md, md


def _reacher_claim(root, lapsrl: dict, td3, ppo) -> str:
    """The Reacher claim's cell of REPORT.md for LaPSRL variants ``{name: returns [S, E]}`` (or ``{name:
    metrics}``) and TD3's and PPO's episode returns ``[S, 300, 1]``, with no oracle."""
    lapsrl = {v: m if isinstance(m, dict) else {"return": m} for v, m in lapsrl.items()}
    S, E = next(iter(lapsrl.values()))["return"].shape
    variants = {v: {"agent": "lapsrl"} for v in lapsrl}
    _write_sweep(root, "reacher", "reacher", variants, lapsrl, E, S)
    for name, r in (("reacher_td3", td3), ("reacher_ppo", ppo)):
        m = {"a": {"episode_return": r, "episode_done": np.ones(r.shape, bool)}}
        _write_sweep(root, name, name, {"a": {"agent": name[8:]}}, m, r.shape[1], S)
    run_cli("report", root, check=True)
    md = (root / "REPORT.md").read_text()
    return next(line for line in md.splitlines() if line.startswith("| reacher |"))


def _variant_rows(root) -> dict[str, list[str]]:
    """``{LaPSRL variant: cells}`` of REPORT.md's table of each LaPSRL variant's comparisons."""
    md = (root / "REPORT.md").read_text()
    table = md.split("### (c) Reacher: each LaPSRL variant")[1].strip().splitlines()
    assert table[0].startswith("| LaPSRL variant | model learns | (1) oracle at the same states"), table[0]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table[2:] if line.startswith("|")]
    return {r[0]: r[1:] for r in rows}


def _model_error(S, E, learns: bool, rng) -> np.ndarray:
    """A one-step model error ``[S, E]``: from a prior draw's 0.045 m down to 1 mm, or staying there."""
    level = 0.001 + 0.044 * np.exp(-np.arange(E) / 2.0) if learns else np.full(E, 0.045)
    return level * rng.lognormal(0.0, 0.1, (S, E))


def test_reacher_claim_is_judged_at_the_same_data(tmp_path):
    # LaPSRL's 10 episodes against TD3 and PPO over the same episodes (the last tenth: episode 10)
    S = 3
    lap = np.full((S, 10), -6.0)
    lap[:, -1] = [-4.0, -4.2, -3.8]
    td3 = np.full((S, 300, 1), -2.0)  # better late, but not at the same data
    td3[:, 9, 0] = [-20.0, -21.0, -19.0]
    ppo = np.full((S, 300, 1), -30.0)
    ppo[:, 9, 0] = [-4.1, -3.9, -4.0]  # as good as LaPSRL at episode 10
    claim = _reacher_claim(tmp_path, {"learns": lap}, td3, ppo)
    assert "at the same data (episodes 10-10): LaPSRL returns -4" in claim, claim
    assert "TD3 -20.000 (+27.2 s.e.: agrees)" in claim  # 16 / hypot(0.115, 0.577)
    assert "PPO -4.000 (+0.0 s.e.: differs)" in claim
    # no oracle: returns, not regrets, the highest first (TD3's -2 at the end, then LaPSRL's, then PPO's)
    assert "ours, highest final return first: TD3 -2.000 after 300 episodes; LaPSRL -4.000" in claim, claim
    assert claim.index("LaPSRL -4.000 after 10") < claim.index("PPO -30.000 after 300")


def test_reacher_claim_judges_each_lapsrl_variant(tmp_path):
    # two LaPSRL variants whose models learn: one above TD3 at the same data, one below it; the best one's
    # verdict in the claims' cell, then each variant's three comparisons in a table of their own
    S, rng = 3, np.random.default_rng(0)
    good, poor = np.full((S, 10), -6.0), np.full((S, 10), -6.0)
    good[:, -1] = [-4.0, -4.2, -3.8]
    poor[:, -1] = [-25.0, -26.0, -24.0]
    td3, ppo = np.full((S, 300, 1), -2.0), np.full((S, 300, 1), -2.0)
    td3[:, 9, 0], ppo[:, 9, 0] = [-21.0, -20.0, -19.0], [-31.0, -30.0, -29.0]
    lap = {
        v: {"return": r, "model_error": _model_error(S, 10, True, rng)}
        for v, r in (("good", good), ("poor", poor))
    }
    claim = _reacher_claim(tmp_path, lap, td3, ppo)
    assert "at the same data (episodes 10-10): LaPSRL: good returns -4" in claim, claim
    assert (
        "which comparison carries the claim: LaPSRL against TD3 and PPO at equal data (episodes 10-10)"
        in claim
    )
    assert claim.endswith("LaPSRL: good: agrees; LaPSRL: poor: differs |"), claim
    rows = _variant_rows(tmp_path)
    # good: 16 / hypot(0.115, 0.577) = +27.2 over TD3, 26 / 0.589 = +44.2 over PPO;
    # poor: -5 / hypot(0.577, 0.577) = -6.1 and +6.1. At their own end (episodes 271-300: -2 for both
    # baselines, no spread) LaPSRL's last tenth (episode 10) is lower: -2 / 0.115 = -17.3 s.e.
    assert rows["LaPSRL: good"][0].startswith("yes: ")
    assert rows["LaPSRL: good"][1:] == [
        "n/a",  # no oracle
        "-4.000 (TD3 +27.2 s.e., PPO +44.2 s.e.)",
        "-4.000 (TD3 -2.000: -17.3 s.e., lower; PPO -2.000: -17.3 s.e., lower)",
        "agrees",
    ], rows
    assert (
        rows["LaPSRL: poor"][2] == "-25.000 (TD3 -6.1 s.e., PPO +6.1 s.e.)"
        and rows["LaPSRL: poor"][4] == "differs"
    )
    md = (tmp_path / "REPORT.md").read_text()
    assert "(3) TD3 and PPO at their own end (last 10%: TD3 episodes 271-300, PPO episodes 271-300)" in md


def test_a_lapsrl_variant_whose_model_does_not_learn_gets_no_claim(tmp_path):
    # the paper-literal Reacher case: a variant whose chains stay at their prior draw (its model error flat)
    # and whose returns still beat TD3's and PPO's at the same data, better even than the variant that learns
    S, E, rng = 5, 20, np.random.default_rng(1)
    ret = {v: np.full((S, E), -6.0) for v in ("learns", "flat")}
    ret["learns"][:, -2:] = rng.normal(-4.0, 0.1, (S, 2))
    ret["flat"][:, -2:] = rng.normal(-3.0, 0.1, (S, 2))
    lap = {
        v: {"return": r, "model_error": _model_error(S, E, v == "learns", rng), "train_nll": np.ones((S, E))}
        for v, r in ret.items()
    }
    td3, ppo = np.full((S, 300, 1), -2.0), np.full((S, 300, 1), -2.0)
    td3[:, 18:20, 0], ppo[:, 18:20, 0] = rng.normal(-20, 1, (S, 2)), rng.normal(-30, 1, (S, 2))
    claim = _reacher_claim(tmp_path, lap, td3, ppo)
    # the claims' cell: the best variant at the same data is the one that learns; the other is named as not
    # learning, never as agreeing
    assert not any("flat" in part and "agrees" in part for part in claim.split(";")), claim
    assert "at the same data (episodes 19-20): LaPSRL: learns returns -3.9" in claim, claim
    assert "LaPSRL: flat: does not learn: no claim" in claim, claim
    assert "(its model does not learn)" in claim.split("LaPSRL: flat")[1].split(";")[0], claim
    rows = _variant_rows(tmp_path)
    flat = rows["LaPSRL: flat"]
    assert flat[0].startswith("no: 0.04") and flat[4] == "does not learn: no claim", flat
    assert flat[2].startswith("-3.0") and "agrees" not in " ".join(flat), flat  # its figures stay, no verdict
    assert rows["LaPSRL: learns"][0].startswith("yes: 0.0") and rows["LaPSRL: learns"][4] == "agrees", rows
    md = (tmp_path / "REPORT.md").read_text()
    reacher_row = next(line for line in md.splitlines() if line.startswith("| LaPSRL: flat |"))
    assert reacher_row.endswith(" | no: " + flat[0][4:] + " | 1.00 -> 1.00 |"), reacher_row
    # no variant learns: no claim at all
    lap["learns"]["model_error"] = _model_error(S, E, False, rng)
    claim = _reacher_claim(tmp_path, lap, td3, ppo)
    assert "at the same data (episodes 19-20): no LaPSRL variant whose model learns: no claim" in claim, claim
    assert "agrees" not in claim, claim


def test_learning_test_passes_a_model_that_learns_and_fails_one_that_does_not():
    from lapsrl_mjx.paper_report.stats import learning_test

    rng = np.random.default_rng(2)
    S, E = 50, 100
    noise = rng.lognormal(0.0, 0.2, (S, E))
    learns = (0.001 + 0.044 * np.exp(-np.arange(E) / 10.0)) * noise
    t = learning_test(learns)
    assert t["learns"] is True and t["k"] == 10 and t["seeds"] == S, t
    assert t["first"] == pytest.approx(learns[:, :10].mean()) and t["last"] == pytest.approx(
        learns[:, -10:].mean()
    )
    assert t["fall"] > 0.9 and t["z"] < -10, t
    # a prior draw: the error stays where it started
    flat = learning_test(0.045 * noise)
    assert flat["learns"] is False and abs(flat["fall"]) < 0.1 and abs(flat["z"]) < 3, flat
    # a fall that 50 seeds find significant but that is small: a drift, not learning
    drift = 0.045 * np.linspace(1.0, 0.9, E) * rng.lognormal(0.0, 0.01, (S, E))
    d = learning_test(drift)
    assert d["z"] < -10 and d["fall"] < 0.5 and d["learns"] is False, d
    # a large mean fall that the seeds do not agree on: not significant
    split = np.ones((2, 10))
    split[:, -1] = [0.0, 0.8]  # differences -1 and -0.2: mean -0.6, s.e. 0.4 (z -1.5); fall 60%
    s2 = learning_test(split)
    assert s2["fall"] == pytest.approx(0.6) and s2["z"] == pytest.approx(-1.5) and s2["learns"] is False, s2
    assert learning_test(split, z=1.0)["learns"] is True
    # not testable: one seed, or too few episodes for a first and a last tenth apart
    assert learning_test(learns[:1])["learns"] is None
    assert learning_test(learns[:, :1])["learns"] is None
    # a seed with no finite value in a part is left out
    holes = learns.copy()
    holes[0, :10] = np.nan
    h = learning_test(holes)
    assert h["seeds"] == S - 1 and h["learns"] is True, h


def test_record_keeps_finished_sweeps_and_reproduce_from_it_runs_only_the_rest(tmp_path, capsys):
    from lapsrl_mjx import record, reproduce

    plan = tmp_path / "paper.toml"
    plan.write_text(
        _entry("bandit", ["psrl"], ["seeds=2", "episodes=4", "chunk=2"])
        + _entry("cartpole", ["psrl"], ["seeds=2", "episodes=4", "chunk=2", "horizon=30"])
    )
    kw = {"quick": True, "plan_path": plan, "report": False}
    first, rec, second = tmp_path / "first", tmp_path / "record", tmp_path / "second"
    assert reproduce.run(first, only=["bandit"], **kw) == 0
    # a partial cartpole (its call cut off after a chunk) is not finished: the record leaves it out
    ticks = iter([0.0, 9.999])  # the cartpole starts with 1 ms left: it stops after its first chunk
    assert (
        reproduce.run(first, only=["cartpole"], time_limit=10.0, clock=lambda: next(ticks, 11.0), **kw) == 3
    )
    assert json.loads((first / "cartpole" / "psrl" / "summary.json").read_text())["episodes_done"] == 2
    assert record.transfer(first, rec, quick=True, plan_path=plan) == ["bandit"]
    assert sorted(p.name for p in (rec / "bandit").rglob("*") if p.is_file()) == [
        "metrics.npz",
        "summary.json",
        "sweep.json",
    ]
    assert not (rec / "cartpole").exists() and not (rec / "checkpoints").exists()
    calls = json.loads((rec / "reproduce.json").read_text())["sweeps"]["bandit"]["calls"]
    assert [c["status"] for c in calls] == ["done"]
    # a second record of the same folder copies nothing; other settings do not count as finished
    assert record.transfer(first, rec, quick=True, plan_path=plan) == []
    assert record.transfer(first, tmp_path / "r2", quick=True, plan_path=plan, overrides=["seeds=3"]) == []
    # a new reproduce folder starts from the record: the bandit is not run again, the cartpole is
    capsys.readouterr()
    assert reproduce.run(second, resume=True, from_dir=rec, **kw) == 0
    err = capsys.readouterr().err
    assert "bandit: already complete" in err and "cartpole: end:" in err, err
    assert "bandit: start:" not in err
    a, b = (np.load(d / "bandit" / "psrl" / "metrics.npz") for d in (first, second))
    assert all(np.array_equal(a[k], b[k]) for k in a.files)
    ledger = json.loads((second / "reproduce.json").read_text())
    assert len(ledger["sweeps"]["bandit"]["calls"]) == 1 and ledger["sweeps"]["cartpole"]["status"] == "done"
    # and the record of the second folder adds the cartpole, with the calls that ran it
    assert record.transfer(second, rec, quick=True, plan_path=plan) == ["cartpole"]
    assert set(json.loads((rec / "reproduce.json").read_text())["sweeps"]) == {"bandit", "cartpole"}
    with pytest.raises(FileNotFoundError):
        record.transfer(tmp_path / "nowhere", rec, plan_path=plan)


def test_record_command_bad_input_is_one_line(tmp_path):
    proc = run_cli("record", tmp_path / "nowhere", tmp_path / "rec")
    assert proc.returncode == 2 and "no such folder" in proc.stderr, proc.stderr
    proc = run_cli("record", tmp_path, tmp_path / "rec", "--only", "pong")
    assert proc.returncode == 2 and "no sweep 'pong'" in proc.stderr, proc.stderr


def test_wall_times_count_a_group_of_variants_once(tmp_path):
    # two bandit variants that ran as one program share their wall and chunk times; a third ran alone
    from lapsrl_mjx import paper_report

    S, E = 3, 10
    zeros = np.zeros((S, E), np.int32)
    m = {"regret": np.ones((S, E)), "grad_evals": zeros, "capped": zeros.astype(bool)}
    names = ("a", "b", "c")
    _write_sweep(tmp_path, "bandit", "bandit", {n: {} for n in names}, {n: m for n in names}, E, S)
    for n in ("a", "b"):
        f = tmp_path / "bandit" / n / "summary.json"
        store.write_json(f, json.loads(f.read_text()) | {"group": ["a", "b"]})
    paper_report.make(tmp_path, tmp_path)
    lines = (tmp_path / "REPORT.md").read_text().splitlines()
    row = next(line for line in lines if line.startswith("| bandit | n/a |"))  # the wall-time table
    assert "a + b (one program) 1.5; c 1.5 |" in row, row
    assert "| n/a | 1.500 |" in row, row  # chunk times 0.75 for the group and 0.75 for c, not 2.25


def test_wall_times_name_variants_merged_from_the_same_programs_once(tmp_path):
    # g1 and g2 merged from two slices that each ran both as one program (the second also with `alone`),
    # `alone` merged from slices it ran alone but for that second one: one entry for g1 and g2, their wall
    # time the sum of their slices' last calls, named as such
    from lapsrl_mjx import paper_report

    S, E = 4, 10
    names = ("g1", "g2", "alone")
    m = {"regret": np.ones((S, E)), "grad_evals": np.zeros((S, E), np.int32)}
    _write_sweep(tmp_path, "bandit", "bandit", {n: {} for n in names}, {n: m for n in names}, E, S)
    pair, three = ["g1", "g2"], ["g1", "g2", "alone"]
    groups = {"g1": (pair, three), "g2": (pair, three), "alone": (None, three)}
    for n, (first, second) in groups.items():
        slices_ = [{"seed_range": [0, 2], "wall_time_s": 2.0}, {"seed_range": [2, 4], "wall_time_s": 3.5}]
        for r, g in zip(slices_, (first, second), strict=True):
            r.update({"chunk_time_s": 1.0} | ({"group": g} if g else {}))
        f = tmp_path / "bandit" / n / "summary.json"
        store.write_json(f, json.loads(f.read_text()) | {"slices": slices_, "wall_time_s": 5.5})
    paper_report.make(tmp_path, tmp_path)
    lines = (tmp_path / "REPORT.md").read_text().splitlines()
    row = next(line for line in lines if line.startswith("| bandit | n/a |"))  # the wall-time table
    slices_text = "5.5 (the last calls of 2 seed slices)"
    assert f"| g1 + g2 (one program) {slices_text}; alone {slices_text} |" in row, row
    assert "| n/a | 3.000 |" in row, row  # the g1 + g2 slice, the three's slice, alone's own slice: once each
    # b also ran a slice alone (so a's seeds there ran in another program): neither is listed with the other
    from lapsrl_mjx.paper_report.extras import _members

    pair_ = {"group": ["a", "b"]}
    got = _members({"a": {"slices": [pair_, pair_]}, "b": {"slices": [pair_, {}]}, "c": {"group": ["c"]}})
    assert got == {"a": ("a",), "b": ("b",), "c": ("c",)}
    assert _members({"a": {"group": ["a", "b"]}, "b": {"group": ["a", "b"]}})["b"] == ("a", "b")


def test_report_gives_the_pendulum_a_section_and_figure_of_its_own(tmp_path, monkeypatch):
    # beyond the paper: the Pendulum's oracle, LaPSRL and TD3 in a section and a figure of their own, by
    # the Reacher's code (the agent and the oracle pair on `init_state`); Fig. 1 keeps the paper's panels
    from lapsrl_mjx import report

    S, E, rng = 4, 10, np.random.default_rng(2)
    state = rng.normal(size=(S, 12, 2))
    oracle_ret = np.full((S, 12), -140.0)
    oracle_ret[:, E - 1] = [-140.0, -150.0, -160.0, -150.0]  # level (11 x -140 - 150) / 12 = -140.833
    lap_ret = np.full((S, E), -600.0)
    lap_ret[:, -1] = [-150.0, -170.0, -170.0, -160.0]  # same-state regrets in episode 10: 10, 20, 10, 10
    lap = {"return": lap_ret, "init_state": state[:, :E], "model_error": _model_error(S, E, True, rng)}
    _write_sweep(tmp_path, "pendulum", "pendulum", {"lapsrl": {}}, {"lapsrl": lap}, E, S)
    oracle = {"icem": {"return": oracle_ret, "init_state": state}}
    _write_sweep(tmp_path, "pendulum_oracle", "pendulum_oracle", {"icem": {}}, oracle, 12, S)
    td3 = np.full((S, 40, 1), -1200.0)
    td3[:, 30:, 0] = -155.0
    m = {"td3": {"episode_return": td3, "episode_done": np.ones(td3.shape, bool)}}
    _write_sweep(tmp_path, "pendulum_td3", "pendulum_td3", {"td3": {"learning_starts": 5000}}, m, 40, S)
    figs, save = {}, report.save_figure

    def keep(fig, stem):
        figs[stem.name] = fig
        return save(fig, stem)

    monkeypatch.setattr(report, "save_figure", keep)
    paper_report.make(tmp_path, tmp_path)
    assert (tmp_path / "pendulum.png").stat().st_size > 0 and (tmp_path / "pendulum.pdf").exists()
    assert not figs["paper_fig1"].axes[2].get_lines()  # no Reacher results: panel (c) stays empty
    lines = {line.get_label(): line.get_ydata() for line in figs["pendulum"].axes[0].get_lines()}
    assert lines["LaPSRL (10 episodes)"][-1] == pytest.approx(-162.5) and "TD3 (40 episodes)" in lines
    assert lines["iCEM oracle (return -140.83)"][0] == pytest.approx(-140.833, abs=1e-3)  # returns
    md = (tmp_path / "REPORT.md").read_text()
    assert "| reacher | " in md and "not run (sweeps missing)" in md.split("| reacher | ")[1].splitlines()[0]
    sec = md.split("## Beyond the paper: Pendulum-v1")[1].split("\n## ")[0]
    assert "![Pendulum-v1](pendulum.png)" in sec and "random policy" not in sec, sec
    assert "TD3 acts at random for its first 5,000 env steps" in sec, sec
    table, variant = sec.split("### Pendulum-v1: each LaPSRL variant")
    rows = {
        r[0]: r[1:]
        for r in ([c.strip() for c in x.strip("|").split("|")] for x in table.splitlines() if x[:2] == "| ")
    }
    # seeds, episodes, return first and last 10%, its s.e., regret against the oracle's level, same-state
    # regret (mean of 10, 20, 10, 10) and its s.e.
    assert rows["LaPSRL"][:8] == ["4", "10", "-600.000", "-162.500", "4.787", "21.667", "12.500", "2.500"], (
        rows
    )
    assert rows["LaPSRL"][10].startswith("yes: ") and rows["TD3"][6] == "n/a", rows
    assert "one-step error (rad)" in sec and "one-step angle error" in sec
    assert "at the same data (episodes 10-10): LaPSRL returns -162.500; TD3 -1200.000" in sec, sec
    assert "(2) TD3 at equal data (episodes 10-10)" in variant, variant
    assert next(x for x in variant.splitlines() if x.startswith("| LaPSRL |")).endswith("| agrees |"), variant
    # an oracle of other initial states: no same-state regret, the rest of the row stays
    oracle["icem"]["init_state"] = state + 1.0
    _write_sweep(tmp_path, "pendulum_oracle", "pendulum_oracle", {"icem": {}}, oracle, 12, S)
    paper_report.make(tmp_path, tmp_path)
    sec = (tmp_path / "REPORT.md").read_text().split("## Beyond the paper: Pendulum-v1")[1]
    row = next(x for x in sec.splitlines() if x.startswith("| LaPSRL |"))
    assert [c.strip() for c in row.strip("|").split("|")][6:8] == ["21.667", "n/a"], row
