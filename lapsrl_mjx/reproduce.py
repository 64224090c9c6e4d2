"""``lapsrl-mjx reproduce``: every sweep of the paper's Fig. 1 (``sweeps/paper.toml``, ``plan.py``) in order,
resumable, then one report.

Each sweep runs through ``sweep_run.run`` (``lapsrl-mjx run``'s code path; quick mode only adds ``--set``
items) into ``OUT/<sweep>/``, checkpoints in ``OUT/checkpoints/<sweep>/``. A missing sweep file is skipped,
a failing sweep reported and the next run. The ledger ``OUT/reproduce.json`` keeps every call's status and
wall time (updated every few seconds, so a call cut off at a deadline counts up to its last update).
"""

from __future__ import annotations

import contextlib
import shutil
import sys
import threading
import time
from pathlib import Path

from lapsrl_mjx import plan, store

HEARTBEAT_S = 5.0


def _log(msg: str) -> None:
    print(f"reproduce: {msg}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def _heartbeat(ledger: store.Ledger, call: dict):
    """Update ``call['wall_time_s']`` in the ledger every few seconds while the body runs."""
    t0 = time.perf_counter()
    stop = threading.Event()

    def beat():
        while not stop.wait(HEARTBEAT_S):
            call["wall_time_s"] = round(time.perf_counter() - t0, 1)
            ledger.write()

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        yield t0
    finally:
        stop.set()
        thread.join()
        call["wall_time_s"] = round(time.perf_counter() - t0, 1)


def run(
    out: Path,
    *,
    quick: bool = False,
    resume: bool = False,
    fresh: bool = False,
    overrides: list[str] = (),
    only: list[str] | None = None,
    plan_path: str | Path | None = None,
    report: bool = True,
    quiet: bool = True,
    time_limit: float | None = None,
    prune: bool = False,
    from_dir: str | Path | None = None,
    clock=time.perf_counter,
) -> int:
    """Run the paper's sweeps into ``out`` and draw the report, as ``lapsrl-mjx reproduce``'s options say.

    ``time_limit`` (seconds of ``clock`` from the start): each sweep gets what is left as its own, later
    ones are not started. ``prune``: delete the checkpoints of finished variants. ``from_dir``: first copy
    in the sweeps that record holds complete (:mod:`lapsrl_mjx.record`).

    Returns:
        0 if every existing sweep finished; 2 for bad input; 1 if a sweep failed (the others still ran);
        3 if none failed but the time limit left some unfinished.
    """
    from lapsrl_mjx import sweep_run, sweeps

    try:
        selected = plan.select(plan_path, quick=quick, overrides=overrides, only=only)
    except plan.PlanError as err:
        print(f"lapsrl-mjx: error: {err}", file=sys.stderr)
        return 2
    out = Path(out)
    ckpt_root = out / store.CHECKPOINTS
    out.mkdir(parents=True, exist_ok=True)
    if from_dir is not None:
        from lapsrl_mjx import record

        try:
            copied = record.transfer(
                from_dir, out, quick=quick, overrides=overrides, only=only, plan_path=plan_path
            )
        except (FileNotFoundError, plan.PlanError) as err:
            print(f"lapsrl-mjx: error: --from: {err}", file=sys.stderr)
            return 2
        _log(f"from {from_dir}/: {', '.join(copied) if copied else 'no sweep that ' + str(out) + '/ lacks'}")
    ledger = store.Ledger(out, quick)
    t_all = clock()

    def one(tag: str, entry: plan.Entry, sets: list[str]) -> str:
        """Run one sweep of the plan (or find it complete); returns its status in the ledger."""
        if not entry.file.exists():
            _log(f"{tag}: MISSING sweep file {entry.file}: skipped")
            return "missing"
        try:
            sweep = entry.load(sets)
        except sweeps.SweepError as err:
            _log(f"{tag}: FAILED, bad input: {err}")
            return "failed"
        res_dir, ck = out / sweep.name, ckpt_root / sweep.name

        def complete(how: str) -> str:
            _log(f"{tag}: already complete in {res_dir}/{how}: skipped")
            if prune:  # e.g. a sweep that --from brought in beside checkpoints of an earlier call
                store.prune(ck, res_dir, sweep)
            return "done"

        if resume and store.sweep_complete(res_dir, sweep):
            return complete("")
        left = None if time_limit is None else time_limit - (clock() - t_all)
        if left is not None and left <= 0:
            _log(f"{tag}: not started (time limit); --resume continues")
            return "not started (time limit)"
        if fresh:
            shutil.rmtree(ck, ignore_errors=True)
        elif not resume and ck.exists() and any(ck.iterdir()):
            _log(f"{tag}: FAILED: {ck}/ holds checkpoints; pass --resume to continue or --fresh to restart")
            return "failed"
        # variants finished in an earlier call are kept (run merges them into sweep.json)
        todo = store.unfinished(res_dir, sweep) if resume else list(sweep.variants)
        if not todo:  # every variant finished, but the call was cut off before sweep.json
            store.add_finished(res_dir, sweep)
            return complete(" (sweep.json written)")
        # the ledger keeps each call as the command that does the same by hand
        argv = ["run", str(entry.file), "--out", str(out), "--checkpoints", str(ckpt_root), "--no-report"]
        argv += (["--resume"] if resume else []) + (["--quiet"] if quiet else [])
        argv += ["--variants", ",".join(todo)] if todo != list(sweep.declared) else []
        argv += [a for s in sets for a in ("--set", s)]
        argv += ["--time-limit", f"{max(left, 1e-3):.3f}"] if left is not None else []  # left > 0 here
        kept = [n for n in sweep.variants if n not in todo]
        _log(
            f"{tag}: start: {sweep.experiment}, {len(todo)} variant(s), {sweep.seeds} seeds, "
            f"{sweep.episodes} episodes" + (f" (finished before: {', '.join(kept)})" if kept else "")
        )
        call = ledger.start(entry.name, argv)
        ledger.set_status(entry.name, "running")
        with _heartbeat(ledger, call):
            try:  # the variants to run, as `lapsrl-mjx run` with argv would load them
                rc = sweep_run.run(
                    entry.load(sets, todo),
                    out,
                    ckpt_root,
                    resume=resume,
                    time_limit=left,
                    quiet=quiet,
                    report=False,
                )
            except Exception as err:  # noqa: BLE001 - report it and go on with the next sweep
                _log(f"{tag}: error: {type(err).__name__}: {err}")
                rc = 1
        if rc == 0:
            store.add_finished(res_dir, sweep)
        if prune:
            store.prune(ck, res_dir, sweep)
        if rc != 0:
            call["status"], word, status = f"failed (exit {rc})", f"FAILED (exit {rc})", "failed"
        elif not store.sweep_complete(res_dir, sweep):  # its time limit came first
            call["status"] = status = "stopped (time limit)"
            word = "stopped at the time limit (--resume continues)"
        else:
            call["status"], word, status = "done", "end", "done"
        _log(f"{tag}: {word}: {call['wall_time_s']:.1f} s")
        return status

    _log(f"{len(selected)} sweep(s) into {out}/ ({'quick' if quick else 'full'} settings)")
    failed, unfinished = [], []
    for i, (entry, sets) in enumerate(selected, 1):
        status = one(f"[{i}/{len(selected)}] {entry.name}", entry, sets)
        ledger.set_status(entry.name, status)
        if status == "failed":
            failed.append(entry.name)
        elif status.endswith("(time limit)"):
            unfinished.append(entry.name)
    _log(f"all sweeps: {clock() - t_all:.1f} s")
    if report:
        from lapsrl_mjx import paper_report

        for p in paper_report.make(out, out, plan_path=plan_path):
            _log(f"wrote {p}")
    if failed:
        _log(f"failed: {', '.join(failed)}")
        return 1
    if unfinished:
        _log(f"unfinished at the time limit: {', '.join(unfinished)}; --resume continues")
        return 3
    return 0
