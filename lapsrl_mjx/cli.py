"""The ``lapsrl-mjx`` command.

    lapsrl-mjx run sweeps/bandit.toml                 # every variant, 50 seeds: results, figure, checkpoints
    lapsrl-mjx run sweeps/bandit.toml --seeds 5 --set episodes=20 --set psrl.prior.std=2.0
    lapsrl-mjx run sweeps/bandit.toml --resume        # continue from the newest checkpoints
    lapsrl-mjx report results/bandit                  # figure (PNG, PDF) and summary.md
    lapsrl-mjx reproduce --quick                      # every sweep of the paper's Fig. 1, then REPORT.md
    lapsrl-mjx report results/paper                   # Fig. 1 (three panels) and REPORT.md, several sweeps
    lapsrl-mjx record results/paper docs/results/paper  # keep the finished sweeps (no checkpoints)
    lapsrl-mjx bench sweeps/bandit.toml               # chunk wall time vs number of seeds
    lapsrl-mjx list                                   # experiments and sweep files

Exit codes: 0 done; 2 bad input (sweep file, override, checkpoint mismatch); 1 other errors.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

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


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lapsrl-mjx",
        description="LaPSRL experiments of the paper, vmapped over seeds on CPU or GPU.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser(
        "run",
        help="run a sweep file: results, figure and checkpoints",
        description="Run every variant of a sweep file for all its seeds at once.",
    )
    r.add_argument("sweep", help="a sweep file, e.g. sweeps/bandit.toml (or a name in sweeps/)")
    # a string, validated with the sweep (one-line error naming the file and the key, exit 2)
    r.add_argument("--seeds", help="number of seeds (overrides the sweep file)")
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a setting: KEY a top-level key, a setting (schedule.alpha_per_n, or its flat name "
        "alpha_per_n) for every variant, or VARIANT.setting",
    )
    r.add_argument("--variants", help="comma-separated subset of variants to run")
    r.add_argument(
        "--seed-range",
        metavar="START:STOP",
        help="run only seeds START..STOP-1 of the sweep's seeds, into VARIANT.seeds_START_STOP/; once the "
        "finished slices cover every seed they are merged into VARIANT/ (lapsrl_mjx/slices.py)",
    )
    r.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    r.add_argument("--fresh", action="store_true", help="delete this sweep's checkpoints first")
    r.add_argument("--out", default="results", help="results root (default: results/)")
    r.add_argument("--checkpoints", default="checkpoints", help="checkpoint root (default: checkpoints/)")
    r.add_argument("--no-checkpoints", action="store_true", help="do not write checkpoints")
    r.add_argument("--no-report", action="store_true", help="skip the figure and summary table")
    r.add_argument("--quiet", action="store_true", help="no progress bar: one line per chunk (for logs)")
    r.add_argument(
        "--time-limit",
        type=float,
        metavar="SECONDS",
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
    rp.add_argument("--quick", action="store_true", help="few seeds and episodes, short sampler budgets")
    rp.add_argument(
        "--out", help="output folder (default: results/paper, or results/paper_quick with --quick)"
    )
    rp.add_argument(
        "--resume", action="store_true", help="continue from the checkpoints; skip finished sweeps"
    )
    rp.add_argument("--fresh", action="store_true", help="delete the checkpoints of the sweeps first")
    rp.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="[SWEEP:]KEY=VALUE",
        help="override for every sweep, or for one with SWEEP: (after the quick overrides)",
    )
    rp.add_argument("--only", help="comma-separated sweep names of sweeps/paper.toml to run")
    rp.add_argument("--plan", help="the paper's sweep list (default: sweeps/paper.toml)")
    rp.add_argument("--no-report", action="store_true", help="skip Fig. 1 and REPORT.md")
    rp.add_argument(
        "--time-limit",
        type=float,
        metavar="SECONDS",
        help="a deadline for the whole reproduction: each sweep gets what is left as its --time-limit, "
        "sweeps after it are not started (exit code 3; --resume continues)",
    )
    rp.add_argument(
        "--prune",
        action="store_true",
        help="delete the checkpoints of the variants whose results are complete (to carry a small folder)",
    )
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
    rc.add_argument("--quick", action="store_true", help="the sweeps of reproduce --quick")
    rc.add_argument(
        "--set", action="append", default=[], metavar="[SWEEP:]KEY=VALUE", help="as for reproduce"
    )
    rc.add_argument("--only", help="comma-separated sweep names of sweeps/paper.toml")
    rc.add_argument("--plan", help="the paper's sweep list (default: sweeps/paper.toml)")

    b = sub.add_parser("bench", help="wall time of one chunk against the number of seeds")
    b.add_argument("sweep", help="a sweep file or a name in sweeps/ (e.g. bandit)")
    b.add_argument("--variant", help="variant to time (default: the first non-exact one)")
    b.add_argument("--seeds", default="1,10,50,200", help="comma-separated seed counts")
    b.add_argument(
        "--loop-seeds", type=int, default=50, help="seeds for the Python-loop baseline (0: no baseline)"
    )
    b.add_argument("--chunk", type=int, default=10, help="episodes in the timed chunk")
    b.add_argument("--repeats", type=int, default=3, help="timed repeats (median)")
    b.add_argument(
        "--loop-repeats",
        type=int,
        help="timed repeats of the Python loop (default: --repeats; each costs S_loop chunks)",
    )
    b.add_argument(
        "--start",
        type=int,
        default=-1,
        help="episodes played untimed before the timed chunk (default: half the sweep's episodes)",
    )
    b.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a setting")
    b.add_argument(
        "--group", action="store_true", help="also time the variant's group (one program) against it alone"
    )
    b.add_argument(
        "--profile",
        type=int,
        default=0,
        metavar="TOP",
        help="profile one more chunk of each vmapped and group program: its TOP largest kernels (0: off)",
    )
    b.add_argument("--out", help="write the rows as JSON here")

    sub.add_parser("list", help="registered experiments and sweep files")
    return p


def _sweep_path(text: str) -> Path:
    p = Path(text)
    if not p.exists() and not p.suffix and (Path("sweeps") / f"{text}.toml").exists():
        return Path("sweeps") / f"{text}.toml"
    return p


def _fail(msg: str, code: int = 2) -> int:
    print(f"lapsrl-mjx: error: {msg}", file=sys.stderr)
    return code


def cmd_run(args) -> int:
    from lapsrl_mjx import sweeps

    if args.time_limit is not None and not args.time_limit >= 0:  # 0: stop after the first chunk
        return _fail(f"--time-limit: expected a number of seconds >= 0, got {args.time_limit}")
    overrides = list(args.set) + ([f"seeds={args.seeds}"] if args.seeds is not None else [])
    only = [v.strip() for v in args.variants.split(",")] if args.variants else None
    try:
        sweep = sweeps.load(_sweep_path(args.sweep), overrides, only)
        if args.seed_range is not None:
            from lapsrl_mjx import slices

            sweep = dataclasses.replace(sweep, seed_range=slices.parse_range(args.seed_range, sweep.seeds))
    except ValueError as err:  # SweepError, SliceError
        return _fail(str(err))
    from lapsrl_mjx import store  # imports jax when it runs: after validation, so bad input fails fast

    return store.run_sweep(
        sweep,
        Path(args.out),
        None if args.no_checkpoints else Path(args.checkpoints),
        resume=args.resume,
        fresh=args.fresh,
        time_limit=args.time_limit,
        quiet=args.quiet,
        report=not args.no_report,
    )


def cmd_report(args) -> int:
    from lapsrl_mjx import report

    dirs = [Path(d) for d in args.results_dir]
    # one folder that is not a folder of sweep folders (e.g. results/bandit): that sweep's own report
    holds_sweeps = len(dirs) == 1 and (
        (dirs[0] / "reproduce.json").exists() or any(dirs[0].glob("*/sweep.json"))
    )
    single = len(dirs) == 1 and args.out is None and not holds_sweeps
    try:
        if single:
            paths = report.make_report(dirs[0])
        else:
            from lapsrl_mjx import paper_report

            out = Path(args.out) if args.out else (dirs[0] if len(dirs) == 1 else Path("results/paper"))
            paths = paper_report.make(dirs, out, plan_path=args.plan)
    except (FileNotFoundError, ValueError, KeyError) as err:
        return _fail(str(err).strip("'\""))
    for p in paths:
        print(f"wrote {p}", file=sys.stderr)
    print(Path(paths[-1]).read_text())
    return 0


def cmd_reproduce(args) -> int:
    from lapsrl_mjx import reproduce

    if args.time_limit is not None and not args.time_limit > 0:
        return _fail(f"--time-limit: expected a positive number of seconds, got {args.time_limit}")
    out = Path(args.out or ("results/paper_quick" if args.quick else "results/paper"))
    only = [v.strip() for v in args.only.split(",") if v.strip()] if args.only else None
    return reproduce.run(
        out,
        quick=args.quick,
        resume=args.resume,
        fresh=args.fresh,
        overrides=list(args.set),
        only=only,
        plan_path=args.plan,
        report=not args.no_report,
        time_limit=args.time_limit,
        prune=args.prune,
        from_dir=args.from_dir,
    )


def cmd_record(args) -> int:
    from lapsrl_mjx import record, reproduce

    only = [v.strip() for v in args.only.split(",") if v.strip()] if args.only else None
    try:
        copied = record.transfer(
            args.src, args.dst, quick=args.quick, overrides=list(args.set), only=only, plan_path=args.plan
        )
    except (FileNotFoundError, reproduce.PlanError) as err:
        return _fail(str(err))
    if copied:
        print(f"record: {', '.join(copied)} copied into {args.dst}/", file=sys.stderr)
    else:
        print(f"record: no finished sweep of {args.src}/ that {args.dst}/ lacks", file=sys.stderr)
    return 0


def cmd_bench(args) -> int:
    from lapsrl_mjx import sweeps

    try:
        seeds_list = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        return _fail(f"--seeds: expected comma-separated seed counts, got {args.seeds!r}")
    if not seeds_list or min(seeds_list) < 1:
        return _fail(f"--seeds: expected seed counts of at least 1, got {args.seeds!r}")
    if args.profile < 0:
        return _fail(f"--profile: expected a number of kernels (0: off), got {args.profile}")
    if args.loop_seeds < 0:
        return _fail(f"--loop-seeds: expected a seed count (0: no loop baseline), got {args.loop_seeds}")
    try:
        sweep = sweeps.load(_sweep_path(args.sweep), list(args.set), [args.variant] if args.variant else None)
    except ValueError as err:
        return _fail(str(err))
    import jax

    from lapsrl_mjx import bench, experiments, grouping, results

    exp = experiments.get(sweep.experiment)
    sweep_all = sweeps.load(_sweep_path(args.sweep), list(args.set)) if args.group else sweep
    name = args.variant or next(
        (n for n, c in sweep.variants.items() if getattr(c, "agent", "") != "psrl"),
        next(iter(sweep.variants)),
    )
    cfg = sweep.variants[name]
    chunk = min(args.chunk, cfg.episodes)
    start = cfg.episodes // 2 if args.start < 0 else args.start
    start = min(start, cfg.episodes - chunk)
    rows = bench.bench_chunk(
        exp,
        cfg,
        seeds_list=seeds_list,
        loop_seeds=args.loop_seeds,
        chunk=chunk,
        repeats=args.repeats,
        loop_repeats=args.loop_repeats,
        start=start,
        group=next(
            list(map(sweep_all.variants.get, g)) for g in grouping.groups(sweep_all.variants) if name in g
        )
        if args.group
        else None,
        profile_top=args.profile,
    )
    dev = results.device_info()
    header = (
        f"bench {sweep.name}/{name}: one chunk of {chunk} episodes after {start} on "
        f"{dev['device_count']} x {dev['device_kind']} ({dev['platform']}), jax {jax.__version__}"
    )
    print(bench.format_table(rows, header))
    if args.out:
        results.write_json(
            Path(args.out), {"header": header, "rows": rows, "device": dev, "versions": results.versions()}
        )
    return 0


def cmd_list(args) -> int:
    import tomllib

    from lapsrl_mjx import experiments

    print("experiments: " + ", ".join(experiments.names()))
    print("sweeps (lapsrl-mjx run FILE):")
    plans = []
    for p in sorted(Path("sweeps").glob("*.toml")):
        try:
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
            print(f"  {p}  (unreadable: {err})")
            continue
        if "sweeps" in doc and "experiment" not in doc:
            plans.append(p)
            continue
        n = len(doc.get("variants", {}))
        print(f"  {p}  [{doc.get('experiment', '?')}, {n} variant{'' if n == 1 else 's'}]")
    for p in plans:
        print(f"plan (lapsrl-mjx reproduce --plan FILE): {p}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    commands = {
        "run": cmd_run,
        "report": cmd_report,
        "reproduce": cmd_reproduce,
        "record": cmd_record,
        "bench": cmd_bench,
        "list": cmd_list,
    }
    return commands[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
