"""``lapsrl-mjx record SRC DST``: what a reproduction finished, copied from one reproduce folder to another.

For every sweep of the plan, at the plan's settings: a complete sweep whole (``sweep.json``, each variant's
``summary.json`` and ``metrics.npz``), else each finished variant and seed slice (merged once they cover
every seed); no checkpoints; the sweeps' calls are added to ``DST/reproduce.json``. What ``DST`` holds
finished is kept; a sweep it holds of another identity is replaced. ``reproduce --from DST`` copies back.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from lapsrl_mjx import store


def _copy_folder(src: Path, dst: Path, files) -> None:
    """Replace ``dst`` by ``src``'s ``files`` (written aside, then moved into place)."""
    tmp = dst.with_name(dst.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for f in files:
        (tmp / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src / f, tmp / f)
    shutil.rmtree(dst, ignore_errors=True)
    tmp.rename(dst)


def _transfer_sweep(src: Path, dst: Path, sweep) -> list[str]:
    """Copy what ``src`` finished of ``sweep`` and ``dst`` lacks; returns the folders copied or merged."""
    from lapsrl_mjx import slices

    if store.sweep_complete(dst, sweep):
        return []
    old = store.read_json(dst / store.SWEEP_FILE)
    if old is not None and not store.RunIdentity.of(sweep).matches(old):  # of other settings: replaced
        shutil.rmtree(dst)
    if store.sweep_complete(src, sweep):
        files = [store.SWEEP_FILE] + [f"{v}/{f}" for v in sweep.variants for f in store.FILES]
        _copy_folder(src, dst, files)
        return list(sweep.variants)
    copied = []
    for name, cfg in sweep.variants.items():
        if store.finished(dst / name, cfg, sweep):
            continue
        if store.finished(src / name, cfg, sweep):
            _copy_folder(src / name, dst / name, store.FILES)
            copied.append(name)
            continue
        have = slices.finished_slices(dst, name, cfg, sweep)
        for rng, folder in slices.finished_slices(src, name, cfg, sweep).items():
            if rng not in have:
                _copy_folder(folder, dst / folder.name, store.FILES)
                copied.append(folder.name)
        if slices.merge(dst, name, cfg, sweep):
            copied.append(name)
    if any(store.finished(dst / n, c, sweep) for n, c in sweep.variants.items()):
        store.add_finished(dst, sweep)
    return copied


def transfer(
    src: str | Path,
    dst: str | Path,
    *,
    quick: bool = False,
    overrides: list[str] = (),
    only: list[str] | None = None,
    plan_path: str | Path | None = None,
) -> list[str]:
    """Copy from reproduce folder ``src`` into ``dst`` what ``src`` finished of every plan sweep (the full or,
    with ``quick``, quick settings; ``overrides`` as reproduce's ``--set``) and ``dst`` lacks. Returns the
    sweeps copied from. Raises ``FileNotFoundError`` (no ``src``) or ``plan.PlanError``."""
    from lapsrl_mjx import plan, sweeps

    src, dst = Path(src), Path(dst)
    if not src.is_dir():
        raise FileNotFoundError(f"{src}: no such folder")
    copied = {}  # sweep name: complete in dst
    for entry, sets in plan.select(plan_path, quick=quick, overrides=overrides, only=only):
        if not entry.file.exists():
            continue
        try:
            sweep = entry.load(sets)
        except sweeps.SweepError:
            continue  # reproduce reports a bad sweep file; here it has nothing to copy
        if (src / sweep.name).is_dir() and _transfer_sweep(src / sweep.name, dst / sweep.name, sweep):
            copied[entry.name] = store.sweep_complete(dst / sweep.name, sweep)
    if copied:  # a sweep is "done" where it is complete in dst, else "partial"
        have, add = store.Ledger(dst, quick), store.Ledger(src, quick)
        for name, complete in copied.items():
            have.add_calls(add, name, "done" if complete else "partial")
        have.write()
    return list(copied)
