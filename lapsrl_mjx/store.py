"""The results folder of sweeps: its layout, what "finished" means, and the one atomic write (no jax,
nothing printed). Layout, for a results root ``OUT`` and a checkpoint root ``CKPT``::

    OUT/<sweep>/sweep.json                   the sweep, resolved: every listed variant's config (sweep_record)
    OUT/<sweep>/<variant>/summary.json       a variant's record (sweep_run.variant_record)
    OUT/<sweep>/<variant>/metrics.npz        its metrics, [seeds, episodes, ...]
    OUT/<sweep>/<variant>.seeds_A_B/         a seed slice of it (folder_name; slices.py merges them)
    CKPT/<sweep>/<variant or slice folder>/  orbax checkpoints (runner, checkpointing.py)

A reproduce folder is such an ``OUT`` with its ledger ``OUT/reproduce.json`` and ``CKPT = OUT/checkpoints``.
A folder is :func:`finished` for a config when its summary.json has the sweep's :class:`RunIdentity`, that
config and every episode (a time limit writes partial results); a sweep is complete when its sweep.json
has the identity and lists every selected variant, each finished (:func:`sweep_complete`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import re
import shutil
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from lapsrl_mjx import settings

SWEEP_FILE = "sweep.json"
SUMMARY = "summary.json"
METRICS = "metrics.npz"
FILES = (SUMMARY, METRICS)  # a variant's or a seed slice's result
LEDGER = "reproduce.json"  # a reproduce folder's ledger: every call of every sweep (reproduce.py)
CHECKPOINTS = "checkpoints"  # a reproduce folder's checkpoint root
_SLICE = re.compile(r"^(?P<variant>.+)\.seeds_(?P<a>\d+)_(?P<b>\d+)$")


class RunIdentity(NamedTuple):
    """What a result must share with a sweep to be of it (besides each variant's config)."""

    experiment: str
    seeds: int
    episodes: int
    seed: int

    @classmethod
    def of(cls, sweep) -> RunIdentity:
        """The identity of a loaded sweep (``sweeps.Sweep``)."""
        return cls(sweep.experiment, sweep.seeds, sweep.episodes, sweep.seed)

    def matches(self, record: dict) -> bool:
        """Whether a ``summary.json`` or ``sweep.json`` record has this identity."""
        return all(record.get(k) == v for k, v in self._asdict().items())


def folder_name(variant: str, seed_range: tuple[int, int] | None) -> str:
    """A variant's results and checkpoint folder: its name, or for seeds ``A..B-1`` of it (a slice)
    ``VARIANT.seeds_A_B``."""
    return variant if seed_range is None else f"{variant}.seeds_{seed_range[0]}_{seed_range[1]}"


def parse_name(name: str) -> tuple[str, int, int] | None:
    """A slice folder's name ``V.seeds_A_B`` as ``(V, A, B)``; ``None`` for any other name."""
    m = _SLICE.match(name)
    return (m["variant"], int(m["a"]), int(m["b"])) if m else None


def slice_folders(sweep_dir: Path) -> list[tuple[Path, tuple[str, int, int]]]:
    """``(folder, (V, A, B))`` of every seed slice folder in ``sweep_dir``, by name."""
    found = ((d, parse_name(d.name)) for d in sorted(Path(sweep_dir).glob("*.seeds_*_*")))
    return [(d, parsed) for d, parsed in found if parsed is not None]


def has_result(folder: Path) -> bool:
    """Whether ``folder`` holds a result (both its files; finished or not)."""
    return all((Path(folder) / f).exists() for f in FILES)


def read_json(path: Path, default: Any = None) -> Any:
    """The JSON in ``path``, or ``default`` where there is no such file."""
    path = Path(path)
    return json.loads(path.read_text()) if path.exists() else default


def read_summary(folder: Path) -> dict:
    """A variant's or slice's ``summary.json``."""
    return json.loads((Path(folder) / SUMMARY).read_text())


def episodes_done(summary: dict) -> int:
    """The episodes a ``summary.json`` holds (all, in one written before ``episodes_done`` was kept)."""
    return int(summary.get("episodes_done", summary["episodes"]))


def ran_all(summary: dict) -> bool:
    """Whether a ``summary.json`` holds every episode of its run (whatever sweep it is of)."""
    return "episodes" in summary and episodes_done(summary) >= summary["episodes"]


def episodes_of(folder: Path, cfg, sweep) -> int | None:
    """The episodes ``folder`` holds of this config (all of them when finished, fewer for a run its time
    limit stopped), or ``None`` where it holds no result of the sweep's identity and this config."""
    if not has_result(folder):
        return None
    record = read_summary(folder)
    if not RunIdentity.of(sweep).matches(record):
        return None
    # read as the config is now (lenient): settings since removed left out, those added since at their default
    try:
        have = settings.build(type(cfg), record.get("config") or {}, lenient=True)
    except (TypeError, ValueError):
        return None
    return episodes_done(record) if settings.to_dict(have) == settings.to_dict(cfg) else None


def finished(folder: Path, cfg, sweep) -> bool:
    """Whether ``folder`` (a variant's or a seed slice's) holds the finished results of this config."""
    return episodes_of(folder, cfg, sweep) == sweep.episodes


def unfinished(sweep_dir: Path, sweep) -> list[str]:
    """The selected variants of ``sweep`` not finished in ``sweep_dir``, in order."""
    return [n for n, c in sweep.variants.items() if not finished(Path(sweep_dir) / n, c, sweep)]


def sweep_complete(sweep_dir: Path, sweep) -> bool:
    """Whether ``sweep_dir`` holds every selected variant of ``sweep`` finished, and a sweep.json of the
    sweep's identity that lists them."""
    record = read_json(Path(sweep_dir) / SWEEP_FILE)
    return (
        record is not None
        and RunIdentity.of(sweep).matches(record)
        and all(n in record.get("variants", {}) for n in sweep.variants)
        and not unfinished(sweep_dir, sweep)
    )


def holds_sweeps(folder: Path) -> bool:
    """Whether ``folder`` is a reproduce folder or a folder of sweep folders (not one sweep's)."""
    folder = Path(folder)
    return (folder / LEDGER).exists() or any(folder.glob(f"*/{SWEEP_FILE}"))


def sweep_folders(folder: Path) -> list[Path]:
    """``folder`` where it is a sweep's results folder (holds sweep.json), else its subfolders that are."""
    folder = Path(folder)
    if (folder / SWEEP_FILE).exists():
        return [folder]
    return sorted(p for p in folder.iterdir() if (p / SWEEP_FILE).exists())


def sweep_record(sweep, variants: dict, wall_time_s: float | None) -> dict:
    """The ``sweep.json`` record of ``sweep`` listing ``variants`` (``{variant: config as a dict}``)."""
    return {
        "name": sweep.name,
        "path": sweep.path,
        **RunIdentity.of(sweep)._asdict(),
        "description": sweep.description,
        "chunk": sweep.chunk,
        **({"group": True} if sweep.group else {}),
        "variants": variants,
        "wall_time_s": wall_time_s,
    }


def _in_file_order(variants: dict, sweep) -> dict:
    rank = {n: i for i, n in enumerate(sweep.declared)}
    return dict(sorted(variants.items(), key=lambda kv: rank.get(kv[0], len(rank))))


def list_run(sweep_dir: Path, sweep, names, wall_time_s: float) -> None:
    """Write sweep.json after a run of the variants ``names``, listing them beside those an earlier run of the
    same identity listed whose metrics are there, in the file's order (under a lock: runs may end at once)."""
    sweep_dir = Path(sweep_dir)
    sweep_dir.mkdir(parents=True, exist_ok=True)
    new = {n: settings.to_dict(sweep.variants[n]) for n in names}
    with locked(sweep_dir / ".sweep.lock"):
        old = read_json(sweep_dir / SWEEP_FILE)
        if old is not None and RunIdentity.of(sweep).matches(old):
            kept = {k: v for k, v in old.get("variants", {}).items() if (sweep_dir / k / METRICS).exists()}
            new = {**kept, **new}
        write_json(sweep_dir / SWEEP_FILE, sweep_record(sweep, _in_file_order(new, sweep), wall_time_s))


def add_finished(sweep_dir: Path, sweep) -> None:
    """List in sweep.json (written if there is none: a call cut off before the end writes none) the variants
    finished in earlier calls that it lacks; a sweep.json of another identity is left as it is."""
    sweep_dir = Path(sweep_dir)
    record = read_json(sweep_dir / SWEEP_FILE) or sweep_record(sweep, {}, None)
    if not RunIdentity.of(sweep).matches(record):
        return
    have = dict(record.get("variants", {}))
    for n, c in sweep.variants.items():
        if n not in have and finished(sweep_dir / n, c, sweep):
            have[n] = read_summary(sweep_dir / n)["config"]
    record["variants"] = _in_file_order(have, sweep)
    if record.get("wall_time_s") is None:  # written here: the variants' own wall times, added up
        record["wall_time_s"] = float(sum(read_summary(sweep_dir / n)["wall_time_s"] for n in have))
    write_json(sweep_dir / SWEEP_FILE, record)


def prune(ckpt_dir: Path, sweep_dir: Path, sweep) -> None:
    """Delete the checkpoints of every variant of ``sweep`` whose results in ``sweep_dir`` are finished."""
    for n, c in sweep.variants.items():
        if finished(Path(sweep_dir) / n, c, sweep):
            shutil.rmtree(Path(ckpt_dir) / n, ignore_errors=True)


@contextlib.contextmanager
def locked(path: Path):
    """An exclusive advisory lock on ``path`` (POSIX; elsewhere no lock: run variants one at a time)."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    with open(path, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        yield


class Ledger:
    """A reproduce folder's ``reproduce.json``: per sweep, its status and the calls that ran it (start, argv,
    wall time, status); ``quick`` for quick settings. Thread-safe."""

    def __init__(self, folder: Path, quick: bool):
        self.path = Path(folder) / LEDGER
        self.lock = threading.Lock()
        self.data = read_json(self.path) or {"sweeps": {}}
        self.data["quick"] = quick

    def sweep(self, name: str) -> dict:
        """A sweep's entry, ``{"calls": [...], "status": ...}`` (made empty where there is none)."""
        return self.data["sweeps"].setdefault(name, {"calls": []})

    def start(self, name: str, argv: list[str]) -> dict:
        """A new call of sweep ``name`` (written), returned to update its wall time and status."""
        call = {"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "argv": argv}
        call |= {"wall_time_s": 0.0, "status": "running"}
        with self.lock:
            self.sweep(name)["calls"].append(call)
        self.write()
        return call

    def add_calls(self, other: Ledger, name: str, status: str) -> None:
        """Add the calls of sweep ``name`` in ``other`` that this one lacks (by start and argv), in order of
        their start, and set the sweep's status (not written)."""
        rec = self.sweep(name)
        seen = {(c.get("started"), tuple(c.get("argv", []))) for c in rec["calls"]}
        for c in other.data["sweeps"].get(name, {}).get("calls", []):
            if (c.get("started"), tuple(c.get("argv", []))) not in seen:
                rec["calls"].append(c)
        rec["calls"].sort(key=lambda c: c.get("started", ""))
        rec["status"] = status

    def set_status(self, name: str, status: str) -> None:
        """Set sweep ``name``'s status and write."""
        with self.lock:
            self.sweep(name)["status"] = status
        self.write()

    def write(self) -> None:
        with self.lock:
            write_json(self.path, self.data)


def _json_default(o):
    if dataclasses.is_dataclass(o):
        return dataclasses.asdict(o)
    return o.tolist() if isinstance(o, np.generic | np.ndarray) else str(o)  # numpy scalars as Python's


def _atomic(path: Path, write) -> None:
    """``write(file)`` to a new file beside ``path`` (per process and thread), then moved onto ``path``: a
    reader, or a call cut off mid-write, sees the old file or the new one whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``path`` (atomically; numpy values and dataclasses as JSON)."""
    text = json.dumps(obj, indent=2, default=_json_default) + "\n"
    _atomic(path, lambda f: f.write(text.encode()))


def write_variant(folder: Path, metrics: dict[str, np.ndarray], summary: dict) -> None:
    """Write a variant's or slice's result: ``metrics.npz``, then ``summary.json`` (each atomically)."""
    _atomic(Path(folder) / METRICS, lambda f: np.savez_compressed(f, **metrics))
    write_json(Path(folder) / SUMMARY, summary)


def read(sweep_dir: Path) -> tuple[dict, dict[str, dict[str, np.ndarray]], dict[str, dict]]:
    """``(sweep_json, {variant: metrics}, {variant: summary})`` of the listed variants that have metrics."""
    sweep_dir = Path(sweep_dir)
    if not (sweep_dir / SWEEP_FILE).exists():
        raise FileNotFoundError(
            f"{sweep_dir} holds no {SWEEP_FILE}: is it a results folder of 'lapsrl-mjx run'?"
        )
    sweep = read_json(sweep_dir / SWEEP_FILE)
    metrics, summaries = {}, {}
    for name in sweep["variants"]:
        d = sweep_dir / name
        if (d / METRICS).exists():
            with np.load(d / METRICS) as z:
                metrics[name] = {k: z[k] for k in z.files}
            summaries[name] = read_summary(d)
    return sweep, metrics, summaries
