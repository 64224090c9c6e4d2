"""The arguments of the ``lapsrl-mjx`` command (``cli.py`` runs what they name): its five subcommands, their
options and help, and the examples of ``lapsrl-mjx --help``."""

from __future__ import annotations

import argparse

EPILOG = """examples:
  lapsrl-mjx run sweeps/bandit.toml
      run every variant of the bandit sweep (50 seeds); writes results/bandit/ and checkpoints/bandit/
  lapsrl-mjx run sweeps/bandit.toml --seeds 4 --set episodes=10 --variants psrl,lapsrl_gaussian
      a quick look: fewer seeds and episodes, two variants
  lapsrl-mjx run sweeps/bandit.toml --resume
      continue an interrupted run from its newest checkpoint (same config required)
  lapsrl-mjx report results/bandit
      redraw the figure and the summary table
  lapsrl-mjx reproduce --quick --out results/paper_quick
      the paper's Fig. 1 end to end with few seeds and episodes (the CPU check of the pipeline)
  lapsrl-mjx reproduce --resume
      every sweep of sweeps/paper.toml, 50 seeds, continuing from the checkpoints in results/paper/
  lapsrl-mjx report results/paper      (or: lapsrl-mjx report results/bandit results/cartpole --out DIR)
      the three-panel Fig. 1 and REPORT.md from a reproduce folder or several sweep folders
  lapsrl-mjx record results/paper docs/results/paper
      copy the finished sweeps (results, no checkpoints) into a record; reproduce --resume --from it
      later runs only the others

--set KEY=VALUE takes a top-level key (seeds, episodes, chunk, seed), a config field (applied to
every variant), or VARIANT.FIELD for one variant. Values are TOML: 10, 1e-3, true, "gaussian".
"""


def _flag(p: argparse.ArgumentParser, name: str, help: str) -> None:
    p.add_argument(name, action="store_true", help=help)


def _sets(p: argparse.ArgumentParser, metavar: str, help: str) -> None:
    p.add_argument("--set", action="append", default=[], metavar=metavar, help=help)


def _plan(p: argparse.ArgumentParser, only: str) -> None:
    p.add_argument("--only", help=only)
    p.add_argument("--plan", help="the paper's sweep list (default: sweeps/paper.toml)")


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``lapsrl-mjx``: its five commands and their options."""
    p = argparse.ArgumentParser(
        prog="lapsrl-mjx",
        description="LaPSRL experiments of the paper, vmapped over seeds on CPU or GPU.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    seconds = {"type": float, "metavar": "SECONDS"}

    r = sub.add_parser(
        "run",
        help="run a sweep file: results, figure and checkpoints",
        description="Run every variant of a sweep file for all its seeds at once.",
    )
    r.add_argument("sweep", help="a sweep file, e.g. sweeps/bandit.toml (or a name in sweeps/)")
    # a string, validated with the sweep (one-line error naming the file and the key, exit 2)
    r.add_argument("--seeds", help="number of seeds (overrides the sweep file)")
    _sets(
        r,
        "KEY=VALUE",
        "override a setting: KEY a top-level key, a setting (schedule.alpha_per_n, or its flat name "
        "alpha_per_n) for every variant, or VARIANT.setting",
    )
    r.add_argument("--variants", help="comma-separated subset of variants to run")
    r.add_argument(
        "--seed-range",
        metavar="START:STOP",
        help="run only seeds START..STOP-1 of the sweep's seeds, into VARIANT.seeds_START_STOP/; once the "
        "finished slices cover every seed they are merged into VARIANT/ (lapsrl_mjx/slices.py)",
    )
    _flag(r, "--resume", "continue from the newest checkpoint")
    _flag(r, "--fresh", "delete this sweep's checkpoints first")
    r.add_argument("--out", default="results", help="results root (default: results/)")
    r.add_argument("--checkpoints", default="checkpoints", help="checkpoint root (default: checkpoints/)")
    _flag(r, "--no-checkpoints", "do not write checkpoints")
    _flag(r, "--no-report", "skip the figure and summary table")
    _flag(r, "--quiet", "no progress bar: one line per chunk (for logs)")
    r.add_argument(
        "--time-limit",
        **seconds,
        help="stop after the chunk that ends past SECONDS (checkpoint kept; --resume continues) and write "
        "the episodes done as a partial result; variants not started by then are skipped",
    )

    rep = sub.add_parser(
        "report",
        help="figure and summary table from a results folder; Fig. 1 and REPORT.md from several",
        description="One sweep folder: its figure and summary.md. Several sweep folders, or the folder of "
        "'lapsrl-mjx reproduce': the paper's three-panel Fig. 1 and REPORT.md (sweeps: sweeps/paper.toml).",
    )
    rep.add_argument("results_dir", nargs="+", help="e.g. results/bandit, or results/paper")
    rep.add_argument(
        "--out", help="folder of Fig. 1 and REPORT.md (default: the folder given, else results/paper)"
    )
    rep.add_argument("--plan", help="the paper's sweep list (default: sweeps/paper.toml)")

    rp = sub.add_parser(
        "reproduce",
        help="every sweep of the paper's Fig. 1 in order (resumable), then Fig. 1 and REPORT.md",
        description="Run the sweeps listed in sweeps/paper.toml one after the other into OUT/<sweep>/ "
        "(checkpoints in OUT/checkpoints/), skipping missing sweep files, then draw Fig. 1 and REPORT.md.",
    )
    _flag(rp, "--quick", "few seeds and episodes, short sampler budgets")
    rp.add_argument(
        "--out", help="output folder (default: results/paper, or results/paper_quick with --quick)"
    )
    _flag(rp, "--resume", "continue from the checkpoints; skip finished sweeps")
    _flag(rp, "--fresh", "delete the checkpoints of the sweeps first")
    _sets(
        rp,
        "[SWEEP:]KEY=VALUE",
        "override for every sweep, or for one with SWEEP: (after the quick overrides)",
    )
    _plan(rp, "comma-separated sweep names of sweeps/paper.toml to run")
    _flag(rp, "--no-report", "skip Fig. 1 and REPORT.md")
    rp.add_argument(
        "--time-limit",
        **seconds,
        help="a deadline for the whole reproduction: each sweep gets what is left as its --time-limit, "
        "sweeps after it are not started (exit code 3; --resume continues)",
    )
    _flag(rp, "--prune", "delete the checkpoints of the variants whose results are complete (to carry less)")
    rp.add_argument(
        "--from",
        dest="from_dir",
        metavar="RECORD",
        help="first copy into OUT the sweeps that RECORD (a reproduce folder, e.g. one written by "
        "`lapsrl-mjx record`) holds complete and OUT does not",
    )

    rc = sub.add_parser(
        "record",
        help="copy the finished sweeps of a reproduce folder into a record folder",
        description="Copy into DST every sweep of the paper's plan that SRC holds complete for the plan's "
        "settings (sweep.json, each variant's summary.json and metrics.npz; no checkpoints) and the calls "
        "that ran it (reproduce.json). DST is a reproduce folder: report draws Fig. 1 from it, and "
        "reproduce --resume --from DST starts from its sweeps.",
    )
    rc.add_argument("src", help="a reproduce folder, e.g. results/paper")
    rc.add_argument("dst", help="the record, e.g. docs/results/paper")
    _flag(rc, "--quick", "the sweeps of reproduce --quick")
    _sets(rc, "[SWEEP:]KEY=VALUE", "as for reproduce")
    _plan(rc, "comma-separated sweep names of sweeps/paper.toml")

    sub.add_parser("list", help="registered experiments and sweep files")
    return p
