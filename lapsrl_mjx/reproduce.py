"""``lapsrl-mjx reproduce``: every sweep of the paper's Fig. 1 in order, resumable, then one report.

The list of sweeps, the panel each fills and the ``--quick`` overrides live in ``sweeps/paper.toml``
(``plan.py``). Each sweep runs through ``sweep_run.run``, the function behind ``lapsrl-mjx run``
(same code path, quick mode only adds ``--set`` overrides), into ``OUT/<sweep>/`` with checkpoints in
``OUT/checkpoints/<sweep>/``, so an interrupted reproduction continues with ``--resume``. A sweep whose
file does not exist yet is reported as missing and skipped; one that fails (bad file, checkpoint
mismatch) is reported and the next runs.

``OUT/reproduce.json`` is the ledger: per sweep, every call's wall time (updated every few seconds while
it runs, so a call cut off at a deadline still counts up to its last update) and its status; the report
adds the calls up into the wall time of each sweep.
"""

from __future__ import annotations

import contextlib
import shutil
import sys
import threading
import time
from pathlib import Path

from lapsrl_mjx import store
from lapsrl_mjx.plan import Entry, PlanError, load_plan, split_overrides  # noqa: F401  (the API)

HEARTBEAT_S = 5.0


def _log(msg: str) -> None:
    print(f"reproduce: {msg}", file=sys.stderr, flush=True)


class Ledger:
    """``OUT/reproduce.json``: per sweep, the calls that ran it (wall time, status)."""

    def __init__(self, out: Path, quick: bool):
        self.path = out / store.LEDGER
        self.lock = threading.Lock()
        self.data = store.read_json(self.path) or {"sweeps": {}}
        self.data["quick"] = quick

    def start(self, name: str, argv: list[str]) -> dict:
        call = {
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "argv": argv,
            "wall_time_s": 0.0,
        }
        call["status"] = "running"
        with self.lock:
            self.data["sweeps"].setdefault(name, {"calls": []})["calls"].append(call)
        self.write()
        return call

    def write(self) -> None:
        with self.lock:
            store.write_json(self.path, self.data)

    def set_status(self, name: str, status: str) -> None:
        with self.lock:
            self.data["sweeps"].setdefault(name, {"calls": []})["status"] = status
        self.write()


@contextlib.contextmanager
def _heartbeat(ledger: Ledger, call: dict):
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
    """Run the paper's sweeps into ``out`` and draw the report; returns an exit code.

    With ``time_limit`` (seconds from the start) each sweep runs with what is left as its own
    ``--time-limit`` (it stops after the chunk that ends past it, checkpoint kept), and the sweeps after
    the deadline are not started; ``--resume`` continues all of them. ``clock`` (seconds) measures the
    deadline and the total. With ``prune`` the checkpoints of every variant whose results are complete
    are deleted (``--resume`` skips those variants), so that a folder to carry holds only what resumes.
    With ``from_dir`` (a record, :mod:`lapsrl_mjx.record`) the sweeps it holds complete and ``out`` does
    not are first copied into ``out``; ``--resume`` then skips them.

    Returns:
        0 if every existing sweep finished; 2 for bad input; 1 if a sweep failed (the others still ran);
        3 if none failed but the time limit left some unfinished.
    """
    from lapsrl_mjx import sweep_run, sweeps

    try:
        plan = load_plan(plan_path)
        names = [e.name for e in plan]
        if only:
            unknown = [n for n in only if n not in names]
            if unknown:
                raise PlanError(f"--only: no sweep {unknown[0]!r} in the plan (have: {', '.join(names)})")
        per_sweep = split_overrides(list(overrides), names)
    except PlanError as err:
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
        except (FileNotFoundError, PlanError) as err:
            print(f"lapsrl-mjx: error: --from: {err}", file=sys.stderr)
            return 2
        _log(f"from {from_dir}/: {', '.join(copied) if copied else 'no sweep that ' + str(out) + '/ lacks'}")
    ledger = Ledger(out, quick)
    failed, unfinished = [], []
    t_all = clock()
    selected = [e for e in plan if not only or e.name in only]
    _log(f"{len(selected)} sweep(s) into {out}/ ({'quick' if quick else 'full'} settings)")
    for i, entry in enumerate(selected, 1):
        tag = f"[{i}/{len(selected)}] {entry.name}"
        if not entry.file.exists():
            _log(f"{tag}: MISSING sweep file {entry.file}: skipped")
            ledger.set_status(entry.name, "missing")
            continue
        sets = list(entry.quick if quick else entry.full) + per_sweep[entry.name]
        try:
            sweep = sweeps.load(entry.file, sets, list(entry.variants) or None)
        except sweeps.SweepError as err:
            _log(f"{tag}: FAILED, bad input: {err}")
            ledger.set_status(entry.name, "failed")
            failed.append(entry.name)
            continue
        res_dir = out / sweep.name
        ck = ckpt_root / sweep.name
        if resume and store.sweep_complete(res_dir, sweep):
            _log(f"{tag}: already complete in {res_dir}/: skipped")
            if prune:  # e.g. a sweep that --from brought in beside checkpoints of an earlier call
                store.prune(ck, res_dir, sweep)
            ledger.set_status(entry.name, "done")
            continue
        left = None if time_limit is None else time_limit - (clock() - t_all)
        if left is not None and left <= 0:
            _log(f"{tag}: not started (time limit); --resume continues")
            ledger.set_status(entry.name, "not started (time limit)")
            unfinished.append(entry.name)
            continue
        if fresh:
            shutil.rmtree(ck, ignore_errors=True)
        elif not resume and ck.exists() and any(ck.iterdir()):
            _log(f"{tag}: FAILED: {ck}/ holds checkpoints; pass --resume to continue or --fresh to restart")
            ledger.set_status(entry.name, "failed")
            failed.append(entry.name)
            continue
        # the ledger keeps each call as the command that does the same by hand
        argv = ["run", str(entry.file), "--out", str(out), "--checkpoints", str(ckpt_root), "--no-report"]
        argv += ["--resume"] if resume else []
        argv += ["--quiet"] if quiet else []
        todo = list(sweep.variants)
        if resume:  # variants finished in an earlier call are kept (run merges them into sweep.json)
            todo = store.unfinished(res_dir, sweep)
            if not todo:  # every variant finished, but the call was cut off before sweep.json
                store.add_finished(res_dir, sweep)
                _log(f"{tag}: already complete in {res_dir}/ (sweep.json written): skipped")
                if prune:
                    store.prune(ck, res_dir, sweep)
                ledger.set_status(entry.name, "done")
                continue
        if todo != list(sweep.declared):
            argv += ["--variants", ",".join(todo)]
        for s in sets:
            argv += ["--set", s]
        if left is not None:
            argv += ["--time-limit", f"{max(left, 1e-3):.3f}"]  # left > 0 here
        kept = [n for n in sweep.variants if n not in todo]
        _log(
            f"{tag}: start: {sweep.experiment}, {len(todo)} variant(s), {sweep.seeds} seeds, "
            f"{sweep.episodes} episodes" + (f" (finished before: {', '.join(kept)})" if kept else "")
        )
        call = ledger.start(entry.name, argv)
        ledger.set_status(entry.name, "running")
        with _heartbeat(ledger, call):
            try:  # the variants to run, as `lapsrl-mjx run` with argv would load them
                todo_sweep = sweeps.load(entry.file, sets, todo)
                rc = sweep_run.run(
                    todo_sweep, out, ckpt_root, resume=resume, time_limit=left, quiet=quiet, report=False
                )
            except Exception as err:  # noqa: BLE001 - report it and go on with the next sweep
                _log(f"{tag}: error: {type(err).__name__}: {err}")
                rc = 1
        stopped = False
        if rc == 0:
            store.add_finished(res_dir, sweep)
            stopped = not store.sweep_complete(res_dir, sweep)  # its time limit came first
        if prune:
            store.prune(ck, res_dir, sweep)
        if rc != 0:
            call["status"], word = f"failed (exit {rc})", f"FAILED (exit {rc})"
            ledger.set_status(entry.name, "failed")
            failed.append(entry.name)
        elif stopped:
            call["status"], word = "stopped (time limit)", "stopped at the time limit (--resume continues)"
            ledger.set_status(entry.name, call["status"])
            unfinished.append(entry.name)
        else:
            call["status"], word = "done", "end"
            ledger.set_status(entry.name, "done")
        _log(f"{tag}: {word}: {call['wall_time_s']:.1f} s")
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
