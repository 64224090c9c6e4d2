"""``lapsrl-mjx reproduce``: every sweep of the paper's Fig. 1 in order, resumable, then one report.

The list of sweeps, the panel each fills and the ``--quick`` overrides live in ``sweeps/paper.toml``
(:func:`load_plan`). Each sweep runs through ``lapsrl-mjx run`` itself (same code path, quick mode only
adds ``--set`` overrides), into ``OUT/<sweep>/`` with checkpoints in ``OUT/checkpoints/<sweep>/``, so an
interrupted reproduction continues with ``--resume``. A sweep whose file does not exist yet is reported
as missing and skipped; one that fails (bad file, checkpoint mismatch) is reported and the next runs.

``OUT/reproduce.json`` is the ledger: per sweep, every call's wall time (updated every few seconds while
it runs, so a call cut off at a deadline still counts up to its last update) and its status; the report
adds the calls up into the wall time of each sweep.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shutil
import sys
import threading
import time
import tomllib
from pathlib import Path

PANELS = ("bandit", "cartpole", "reacher")
ROLES = ("oracle", "agents")
DEFAULT_PLAN = "sweeps/paper.toml"
LEDGER = "reproduce.json"
HEARTBEAT_S = 5.0


class PlanError(ValueError):
    """A bad ``paper.toml``; ``str(err)`` is one line naming the file and the entry."""


@dataclasses.dataclass(frozen=True)
class Entry:
    """One sweep of the paper's figure.

    Attributes:
        name: its results folder name.
        file: the sweep file (may not exist yet).
        panel: ``"bandit"``, ``"cartpole"`` or ``"reacher"``.
        role: Reacher only: ``"oracle"`` or ``"agents"`` (empty otherwise).
        label: legend prefix (Reacher agents).
        full: ``--set`` overrides of the full reproduction only (a setting that changes the cost, not the
            run, e.g. TD3's buffer capacity at least its env steps).
        quick: ``--set`` overrides of quick mode.
        variants: run only these variants of the sweep (default: all).
    """

    name: str
    file: Path
    panel: str
    role: str = ""
    label: str = ""
    full: tuple[str, ...] = ()
    quick: tuple[str, ...] = ()
    variants: tuple[str, ...] = ()


def default_plan_path() -> Path:
    """``sweeps/paper.toml`` in the working folder, else the one beside the package."""
    here = Path(DEFAULT_PLAN)
    return here if here.exists() else Path(__file__).resolve().parents[1] / DEFAULT_PLAN


def load_plan(path: str | Path | None = None) -> list[Entry]:
    """The sweeps of ``paper.toml`` in order. Raises :class:`PlanError`."""
    path = Path(path) if path is not None else default_plan_path()
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise PlanError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as err:
        raise PlanError(f"{path}: {err}") from None
    known = {f.name for f in dataclasses.fields(Entry)}
    entries = []
    for i, item in enumerate(raw.get("sweeps", [])):
        where = f"{path}: sweeps[{i}]"
        bad = set(item) - known
        if bad:
            raise PlanError(f"{where}: unknown key {sorted(bad)[0]!r} (known: {', '.join(sorted(known))})")
        for key in ("name", "file", "panel"):
            if not isinstance(item.get(key), str):
                raise PlanError(f"{where}: {key}: expected a string")
        if item["panel"] not in PANELS:
            raise PlanError(f"{where}: panel: must be one of {', '.join(PANELS)}, got {item['panel']!r}")
        role = item.get("role", "")
        if item["panel"] == "reacher" and role not in ROLES:
            raise PlanError(f"{where}: role: a Reacher sweep needs role 'oracle' or 'agents'")
        for key in ("full", "quick"):
            sets = item.get(key, [])
            if not isinstance(sets, list) or not all(isinstance(q, str) and "=" in q for q in sets):
                raise PlanError(f"{where}: {key}: expected a list of KEY=VALUE strings")
        variants = item.get("variants", [])
        if not isinstance(variants, list) or not all(isinstance(v, str) for v in variants):
            raise PlanError(f"{where}: variants: expected a list of variant names")
        entries.append(
            Entry(
                name=item["name"],
                file=(path.parent / item["file"]),
                panel=item["panel"],
                role=role,
                label=item.get("label", ""),
                full=tuple(item.get("full", [])),
                quick=tuple(item.get("quick", [])),
                variants=tuple(variants),
            )
        )
    if not entries:
        raise PlanError(f"{path}: no [[sweeps]] entries")
    return entries


def split_overrides(items: list[str], names: list[str]) -> dict[str, list[str]]:
    """``--set`` items for every sweep (``KEY=VALUE``) or one (``SWEEP:KEY=VALUE``), per sweep name."""
    out = {n: [] for n in names}
    for item in items:
        head, _, _ = item.partition("=")
        if ":" in head:
            sweep, rest = item.split(":", 1)
            if sweep not in out:
                raise PlanError(f"--set {item}: no sweep {sweep!r} (have: {', '.join(names)})")
            out[sweep].append(rest)
        else:
            for n in names:
                out[n].append(item)
    return out


def _log(msg: str) -> None:
    print(f"reproduce: {msg}", file=sys.stderr, flush=True)


class Ledger:
    """``OUT/reproduce.json``: per sweep, the calls that ran it (wall time, status)."""

    def __init__(self, out: Path, quick: bool):
        self.path = out / LEDGER
        self.lock = threading.Lock()
        self.data = json.loads(self.path.read_text()) if self.path.exists() else {"sweeps": {}}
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
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(".tmp")
            tmp.write_text(json.dumps(self.data, indent=2) + "\n")
            tmp.replace(self.path)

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


def variant_done(results_dir: Path, name: str, cfg, sweep) -> bool:
    """Whether ``results_dir/name`` holds the finished results of this variant's config (its summary.json:
    same config, seeds, episodes and base seed, and every episode done: a run stopped by its time limit
    writes a partial result, which is not finished)."""
    d = results_dir / name
    if not (d / "metrics.npz").exists() or not (d / "summary.json").exists():
        return False
    done = json.loads((d / "summary.json").read_text())
    same = all(done.get(k) == getattr(sweep, k) for k in ("seeds", "episodes", "seed"))
    whole = done.get("episodes_done", done.get("episodes")) == done.get("episodes")  # not a partial result
    return same and whole and done.get("config") == json.loads(json.dumps(dataclasses.asdict(cfg)))


def _prune(ckpt_dir: Path, results_dir: Path, sweep) -> None:
    """Delete the checkpoints of every variant of ``sweep`` whose results in ``results_dir`` are finished."""
    for n, c in sweep.variants.items():
        if variant_done(results_dir, n, c, sweep):
            shutil.rmtree(ckpt_dir / n, ignore_errors=True)


def sweep_complete(results_dir: Path, sweep) -> bool:
    """Whether ``results_dir`` holds every selected variant of ``sweep`` (a loaded Sweep), sweep.json too."""
    f = results_dir / "sweep.json"
    if not f.exists():
        return False
    record = json.loads(f.read_text())
    if any(record.get(k) != getattr(sweep, k) for k in ("experiment", "seeds", "episodes", "seed")):
        return False
    return all(n in record.get("variants", {}) for n in sweep.variants) and all(
        variant_done(results_dir, n, c, sweep) for n, c in sweep.variants.items()
    )


def add_finished(results_dir: Path, sweep) -> None:
    """List in sweep.json the variants finished in earlier calls that it lacks, writing it if there is none
    (a call cut off before the sweep's end writes no sweep.json, and the next call runs only the
    unfinished variants, or none)."""
    f = results_dir / "sweep.json"
    keys = ("name", "path", "experiment", "description", "seeds", "episodes", "chunk", "seed")
    fresh = {k: getattr(sweep, k) for k in keys} | {"variants": {}, "wall_time_s": None}
    record = json.loads(f.read_text()) if f.exists() else fresh
    if any(record.get(k) != getattr(sweep, k) for k in ("experiment", "seeds", "episodes", "seed")):
        return
    have = dict(record.get("variants", {}))
    for n, c in sweep.variants.items():
        if n not in have and variant_done(results_dir, n, c, sweep):
            have[n] = json.loads((results_dir / n / "summary.json").read_text())["config"]
    rank = {n: i for i, n in enumerate(sweep.declared)}
    record["variants"] = dict(sorted(have.items(), key=lambda kv: rank.get(kv[0], len(rank))))
    if record.get("wall_time_s") is None:  # written here: the variants' own wall times, added up
        walls = [json.loads((results_dir / n / "summary.json").read_text())["wall_time_s"] for n in have]
        record["wall_time_s"] = float(sum(walls))
    tmp = f.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    tmp.replace(f)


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
    from lapsrl_mjx import cli, sweeps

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
    ckpt_root = out / "checkpoints"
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
        if resume and sweep_complete(res_dir, sweep):
            _log(f"{tag}: already complete in {res_dir}/: skipped")
            if prune:  # e.g. a sweep that --from brought in beside checkpoints of an earlier call
                _prune(ck, res_dir, sweep)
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
        argv = ["run", str(entry.file), "--out", str(out), "--checkpoints", str(ckpt_root), "--no-report"]
        argv += ["--resume"] if resume else []
        argv += ["--quiet"] if quiet else []
        todo = list(sweep.variants)
        if resume:  # variants finished in an earlier call are kept (run merges them into sweep.json)
            todo = [n for n, c in sweep.variants.items() if not variant_done(res_dir, n, c, sweep)]
            if not todo:  # every variant finished, but the call was cut off before sweep.json
                add_finished(res_dir, sweep)
                _log(f"{tag}: already complete in {res_dir}/ (sweep.json written): skipped")
                if prune:
                    _prune(ck, res_dir, sweep)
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
            try:
                rc = cli.main(argv)
            except SystemExit as err:  # argparse
                rc = err.code if isinstance(err.code, int) else 1
            except Exception as err:  # noqa: BLE001 - report it and go on with the next sweep
                _log(f"{tag}: error: {type(err).__name__}: {err}")
                rc = 1
        stopped = False
        if rc == 0:
            add_finished(res_dir, sweep)
            stopped = not sweep_complete(res_dir, sweep)  # its time limit came first
        if prune:
            _prune(ck, res_dir, sweep)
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
