"""The record of a reproduction: its finished sweeps, copied from one reproduce folder to another.

A reproduction longer than one machine's life runs over several machines; each keeps what it finished
only if it leaves the machine. ``lapsrl-mjx record SRC DST`` copies into ``DST`` every sweep of the plan
(``sweeps/paper.toml``) that ``SRC`` holds complete for the plan's settings: its ``sweep.json`` and, per
variant, ``summary.json`` and ``metrics.npz`` (no checkpoints: a complete sweep needs none), and adds
the calls that ran it in ``SRC/reproduce.json`` to ``DST/reproduce.json``. ``DST`` is then a reproduce
folder of its own: ``lapsrl-mjx report DST`` draws Fig. 1 from it, and ``lapsrl-mjx reproduce --resume
--from DST`` starts from its sweeps (the same copy, the other way) and runs only the others.

A sweep that ``DST`` already holds complete for the same settings is left as it is; one it holds
incomplete, or for other settings, is replaced.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

FILES = ("summary.json", "metrics.npz")


def _ledger(folder: Path) -> dict:
    from lapsrl_mjx import reproduce

    f = folder / reproduce.LEDGER
    return json.loads(f.read_text()) if f.exists() else {"sweeps": {}}


def _merge_calls(src: Path, dst: Path, names: list[str], quick: bool) -> None:
    """Add to ``dst``'s ledger the calls of ``names`` in ``src``'s it lacks (same start and argv)."""
    from lapsrl_mjx import reproduce

    have, add = _ledger(dst), _ledger(src)
    have["quick"] = quick
    for name in names:
        rec = have["sweeps"].setdefault(name, {"calls": []})
        seen = {(c.get("started"), tuple(c.get("argv", []))) for c in rec["calls"]}
        for c in add["sweeps"].get(name, {}).get("calls", []):
            if (c.get("started"), tuple(c.get("argv", []))) not in seen:
                rec["calls"].append(c)
        rec["calls"].sort(key=lambda c: c.get("started", ""))
        rec["status"] = "done"
    f = dst / reproduce.LEDGER
    tmp = f.with_suffix(".tmp")
    tmp.write_text(json.dumps(have, indent=2) + "\n")
    tmp.replace(f)


def _copy_sweep(src: Path, dst: Path, variants: list[str]) -> None:
    """Replace ``dst`` by ``src``'s sweep.json and its variants' result files (written aside, then moved)."""
    tmp = dst.with_name(dst.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    shutil.copy2(src / "sweep.json", tmp / "sweep.json")
    for v in variants:
        (tmp / v).mkdir()
        for f in FILES:
            shutil.copy2(src / v / f, tmp / v / f)
    shutil.rmtree(dst, ignore_errors=True)
    tmp.rename(dst)


def transfer(
    src: str | Path,
    dst: str | Path,
    *,
    quick: bool = False,
    overrides: list[str] = (),
    only: list[str] | None = None,
    plan_path: str | Path | None = None,
) -> list[str]:
    """Copy from reproduce folder ``src`` into ``dst`` every plan sweep complete in ``src`` and not in
    ``dst`` (for the full settings, or the quick ones with ``quick``; ``overrides`` as reproduce's
    ``--set``); returns the names copied. Raises ``FileNotFoundError`` when ``src`` is not a folder and
    ``reproduce.PlanError`` for a bad plan, override or ``only`` name."""
    from lapsrl_mjx import reproduce, sweeps

    src, dst = Path(src), Path(dst)
    if not src.is_dir():
        raise FileNotFoundError(f"{src}: no such folder")
    plan = reproduce.load_plan(plan_path)
    names = [e.name for e in plan]
    unknown = [n for n in only or [] if n not in names]
    if unknown:
        raise reproduce.PlanError(f"no sweep {unknown[0]!r} in the plan (have: {', '.join(names)})")
    per_sweep = reproduce.split_overrides(list(overrides), names)
    copied = []
    for entry in plan:
        if (only and entry.name not in only) or not entry.file.exists():
            continue
        sets = list(entry.quick if quick else entry.full) + per_sweep[entry.name]
        try:
            sweep = sweeps.load(entry.file, sets, list(entry.variants) or None)
        except sweeps.SweepError:
            continue  # reproduce reports a bad sweep file; here it has nothing to copy
        if not reproduce.sweep_complete(src / sweep.name, sweep):
            continue
        if reproduce.sweep_complete(dst / sweep.name, sweep):
            continue
        dst.mkdir(parents=True, exist_ok=True)
        _copy_sweep(src / sweep.name, dst / sweep.name, list(sweep.variants))
        copied.append(entry.name)
    if copied:
        _merge_calls(src, dst, copied, quick)
    return copied
