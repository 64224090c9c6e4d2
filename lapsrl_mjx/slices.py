"""Seed slices: a variant run for part of its seeds at a time, then merged into one result.

``lapsrl-mjx run SWEEP --variants V --seed-range A:B`` runs seeds ``A .. B-1``, each with its key of the
whole run, into ``OUT/<sweep>/V.seeds_A_B/`` (the same seeds, initial states and prior draws; floats to a
batch size's rounding, :mod:`lapsrl_mjx.runner`). When finished slices tile ``0 .. seeds-1``,
:func:`merge` writes ``OUT/<sweep>/V/``: the metrics concatenated over seeds, the times summed, the slices
listed under ``slices``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from lapsrl_mjx import results, store


class SliceError(ValueError):
    """A bad ``--seed-range``; ``str(err)`` is one line."""


def runs_text(seeds) -> str:
    """Seed numbers, ascending, as runs of consecutive ones: ``[0, 1, 2, 4]`` -> ``"0-2, 4"``; ``""``
    for none."""
    runs: list[list[int]] = []
    for i in map(int, seeds):
        if runs and runs[-1][1] == i - 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return ", ".join(f"{a}-{b}" if b > a else f"{a}" for a, b in runs)


def parse_range(text: str, seeds: int) -> tuple[int, int]:
    """``"A:B"`` as ``(A, B)`` with ``0 <= A < B <= seeds``; raises :class:`SliceError`."""
    m = re.fullmatch(r"\s*(\d+)\s*:\s*(\d+)\s*", text or "")
    if not m:
        raise SliceError(f"--seed-range: expected START:STOP (e.g. 0:25), got {text!r}")
    a, b = int(m[1]), int(m[2])
    if not 0 <= a < b <= seeds:
        raise SliceError(f"--seed-range: {a}:{b} is not within the sweep's {seeds} seeds (0 <= START < STOP)")
    return a, b


def finished_slices(sweep_dir: Path, variant: str, cfg, sweep) -> dict[tuple[int, int], Path]:
    """``{(A, B): folder}`` of the variant's slices finished for this config (``store.finished``)."""
    return {
        ab: d for ab, (d, done) in progress(sweep_dir, variant, cfg, sweep).items() if done == sweep.episodes
    }


def progress(sweep_dir: Path, variant: str, cfg, sweep) -> dict[tuple[int, int], tuple[Path, int]]:
    """``{(A, B): (folder, episodes done)}`` of the variant's slices of this config and the sweep's
    identity, finished or stopped by a time limit."""
    found = {}
    for d, (v, a, b) in store.slice_folders(sweep_dir):
        done = store.episodes_of(d, cfg, sweep) if v == variant else None
        if done is not None:
            found[(a, b)] = (d, done)
    return found


def cover(ranges, seeds: int) -> list[tuple[int, int]] | None:
    """Ranges among ``ranges`` that tile ``0 .. seeds`` end to end, in order (the first such), or ``None``."""
    by_start: dict[int, list[int]] = {}
    for a, b in ranges:
        by_start.setdefault(a, []).append(b)

    def walk(at: int) -> list[tuple[int, int]] | None:
        if at == seeds:
            return []
        for b in sorted(by_start.get(at, []), reverse=True):
            rest = walk(b)
            if rest is not None:
                return [(at, b), *rest]
        return None

    return walk(0)


def concatenated(folders) -> dict[str, np.ndarray]:
    """The ``metrics.npz`` of slice folders, in the order given, concatenated over seeds; raises
    ``ValueError`` when they hold different metrics."""
    parts = []
    for folder in folders:
        with np.load(Path(folder) / store.METRICS) as z:
            parts.append({k: z[k] for k in z.files})
    if any(p.keys() != parts[0].keys() for p in parts):
        raise ValueError("the slices hold different metrics")
    return {k: np.concatenate([p[k] for p in parts], axis=0) for k in parts[0]}


def merge(sweep_dir: Path, variant: str, cfg, sweep) -> bool:
    """Write ``sweep_dir/variant/`` from the finished slices when they cover every seed; returns whether
    it did (``False``: slices missing, or the variant's result is already there)."""
    from lapsrl_mjx import experiments

    sweep_dir = Path(sweep_dir)
    if (sweep_dir / variant / store.METRICS).exists():
        return False
    have = finished_slices(sweep_dir, variant, cfg, sweep)
    tiles = cover(have, sweep.seeds)
    if tiles is None:
        return False
    records = [store.read_summary(have[r]) for r in tiles]
    try:
        metrics = concatenated([have[r] for r in tiles])
    except ValueError:
        raise ValueError(f"{sweep_dir}: the slices of {variant} hold different metrics") from None
    # the last slice's record, as one run of every seed: its times those of all the slices, each listed
    last = {k: v for k, v in records[-1].items() if k not in ("seed_range", "group", "calls")}
    summary = last | {
        "episodes_done": sweep.episodes,
        "resumed_from": 0,
        "wall_time_s": float(sum(r["wall_time_s"] for r in records)),
        "compile_time_s": float(sum(r.get("compile_time_s") or 0.0 for r in records)),
        # every chunk of every slice: their sum is the GPU time of the whole variant
        "chunk_times_s": [t for r in records for t in r.get("chunk_times_s") or []],
        **results.metrics_record(experiments.get(sweep.experiment), metrics, cfg),
        "slices": [
            {
                "seed_range": list(r),
                "wall_time_s": rec["wall_time_s"],
                "chunk_time_s": float(sum(rec.get("chunk_times_s") or [])),
                "device": rec.get("device"),
                **({"calls": rec["calls"]} if rec.get("calls") else {}),
                **({"environment": rec["environment"]} if rec.get("environment") else {}),
                # the variants its one program ran (their chunk times are this slice's, counted once)
                **({"group": rec["group"]} if rec.get("group") else {}),
            }
            for r, rec in zip(tiles, records, strict=True)
        ],
    }
    store.write_variant(sweep_dir / variant, metrics, summary)
    return True
