"""The ``lapsrl-mjx`` command: each subcommand (``cli_parser.py``: its options and the examples of
``lapsrl-mjx --help``) is a thin shell over one library function (``sweep_run.run``, ``report``,
``reproduce.run``, ``record.transfer``); the benchmark is ``python3 -m benchmarks.tools.bench``.

Exit codes: 0 done; 2 bad input (sweep file, override, checkpoint mismatch); 1 other errors; 3 a
reproduction its --time-limit left unfinished (reproduce --resume continues).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from lapsrl_mjx import cli_parser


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
    from lapsrl_mjx import sweep_run  # imports jax when it runs: after validation, so bad input fails fast

    return sweep_run.run(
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
    from lapsrl_mjx import report, store

    dirs = [Path(d) for d in args.results_dir]
    # one folder that is not a folder of sweep folders (e.g. results/bandit): that sweep's own report
    single = len(dirs) == 1 and args.out is None and not store.holds_sweeps(dirs[0])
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
    from lapsrl_mjx import plan, record

    only = [v.strip() for v in args.only.split(",") if v.strip()] if args.only else None
    try:
        copied = record.transfer(
            args.src, args.dst, quick=args.quick, overrides=list(args.set), only=only, plan_path=args.plan
        )
    except (FileNotFoundError, plan.PlanError) as err:
        return _fail(str(err))
    if copied:
        print(f"record: {', '.join(copied)} copied into {args.dst}/", file=sys.stderr)
    else:
        print(f"record: no finished sweep of {args.src}/ that {args.dst}/ lacks", file=sys.stderr)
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
    args = cli_parser.parser().parse_args(argv)
    commands = {
        "run": cmd_run,
        "report": cmd_report,
        "reproduce": cmd_reproduce,
        "record": cmd_record,
        "list": cmd_list,
    }
    return commands[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
