"""GPU time of a Reacher LaPSRL sweep, estimated from measured SARAH-LD step times.

The sweep's cost is its sequential Langevin steps: ``episodes`` samplings (every episode after the first,
which takes a prior draw) of ``steps`` SARAH-LD steps each, at the step time a benchmark measured. Each
ROW names a benchmark's JSON file and the one row of it to take, ``FILE:KEY=VALUE,...`` (the keys of the
file's rows: ``chains``, ``thin``, ``grad`` in ``benchmarks/studies/mlp_chain.py --out``; ``mode``,
``seeds``, ``group_size`` in ``benchmarks.tools.bench --out``), and may end in ``@K`` for K such runs one
after another (the variants of a sweep run apart). The row's ``us_per_step`` is used as it stands: an
``mlp_chain.py`` row is the SARAH-LD loop alone, a ``bench`` row a whole episode (planning, env steps,
the sampler) divided by its Langevin steps. A ROW that is a number (``226.7@1``) is a step time in
microseconds taken from a table whose JSON file was not kept; it shows as ``given``.

    python3 -m benchmarks.tools.sampler_time --episodes 99 --steps 150000 \\
        docs/results/gpu/mlp_chain_manual_150.json:chains=200 \\
        docs/results/gpu/bench_reacher_group.json:group_size=4 \\
        docs/results/gpu/mlp_chain_manual.json:chains=50,thin=16@4
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _is_number(text: str) -> bool:
    try:
        return float(text) > 0
    except ValueError:
        return False


def _matches(row: dict, key: str, want: str) -> bool:
    if key not in row:
        return False
    have = row[key]
    try:
        return float(have) == float(want)
    except (TypeError, ValueError):
        return str(have) == want


def parse_spec(spec: str) -> tuple[Path, dict[str, str], int]:
    """``FILE[:KEY=VALUE,...][@K]`` -> (file, filters, runs)."""
    runs = 1
    head, at, count = spec.rpartition("@")
    if at and count.isdigit() and head:
        spec, runs = head, int(count)
        if runs < 1:
            raise ValueError(f"{spec}@{count}: the number of runs must be at least 1")
    path, colon, filters = spec.partition(":")
    pairs = {}
    for item in filter(None, (f.strip() for f in filters.split(","))) if colon else ():
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ValueError(f"{spec}: expected KEY=VALUE filters, got {item!r}")
        pairs[key.strip()] = value.strip()
    return Path(path), pairs, runs


def select_row(doc: dict, filters: dict[str, str]) -> dict:
    """The one row of a benchmark file that every filter matches."""
    rows = doc.get("rows") if isinstance(doc, dict) else None
    if not isinstance(rows, list):
        raise ValueError("not a benchmark file: it has no list of rows")
    found = [r for r in rows if all(_matches(r, k, v) for k, v in filters.items())]
    if len(found) != 1:
        raise ValueError(f"{len(found)} rows match {filters or 'no filter'} (of {len(rows)}): name one")
    if not isinstance(found[0].get("us_per_step"), int | float):
        raise ValueError("the row has no us_per_step")
    return found[0]


def device_name(doc: dict) -> str:
    dev = doc.get("device", "?")
    return dev.get("device_kind", "?") if isinstance(dev, dict) else str(dev)


def chains_of(row: dict) -> int | None:
    if "chains" in row:
        return int(row["chains"])
    if "seeds" in row:
        return int(row["seeds"]) * int(row.get("group_size", 1))
    return None


def estimate(us_per_step: float, episodes: int, steps: int, runs: int = 1) -> float:
    """Seconds of ``runs`` runs of ``episodes`` samplings of ``steps`` steps at ``us_per_step``."""
    return runs * episodes * steps * us_per_step * 1e-6


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rows", nargs="+", help="FILE:KEY=VALUE,...[@K], one benchmark row each")
    ap.add_argument("--episodes", type=int, default=99, help="samplings per run (default 99: 100 episodes)")
    ap.add_argument("--steps", type=int, default=150_000, help="SARAH-LD steps per sampling")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.steps < 1:
        ap.error("--episodes and --steps must be at least 1")
    lines = [
        f"{args.episodes} samplings x {args.steps:,} SARAH-LD steps a run",
        "| row | device | chains | us / step | runs | GPU time (s) | (min) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for spec in args.rows:
        try:
            path, filters, runs = parse_spec(spec)
            if _is_number(str(path)) and not filters:
                name, device, row = f"{path} us (given)", "given", {"us_per_step": float(str(path))}
            else:
                doc = json.loads(path.read_text())
                row = select_row(doc, filters)
                name = f"{path.name}:" + ",".join(f"{k}={v}" for k, v in filters.items())
                device = device_name(doc)
        except (OSError, ValueError) as err:
            raise SystemExit(f"{spec}: {err}") from None
        s = estimate(float(row["us_per_step"]), args.episodes, args.steps, runs)
        cells = [name, device, chains_of(row) or "?", f"{row['us_per_step']:.1f}", runs]
        lines.append("| " + " | ".join(map(str, cells)) + f" | {s:,.0f} | {s / 60:.0f} |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
