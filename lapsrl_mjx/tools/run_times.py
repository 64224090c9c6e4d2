"""Wall times of finished runs from their ``summary.json``: chunks, compile and the aggregate rate.

The rate is seeds x work / the sum of the chunk times (compile left out): env steps per second where the
summary gives ``env steps per seed`` (TD3, PPO), else seed-episodes per second. Wall and compile times are
the last call's; the device is each call's card where the summary keeps its ``calls``. ``--episodes A:B``
takes the chunks of episodes A+1..B of a run of one-episode chunks (the part one machine ran, say).

    python -m lapsrl_mjx.tools.run_times docs/results/reacher_td3/td3_summary.json \
        docs/results/reacher_ppo/ppo_summary.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lapsrl_mjx import results, store


def run_times(summary: dict, episodes: tuple[int, int] | None = None) -> dict:
    """The row of one run (of its episodes A+1..B only, with ``episodes`` ``(A, B)``)."""
    chunks = [float(t) for t in summary.get("chunk_times_s") or []]
    if not chunks:
        raise ValueError("the summary lists no chunk times (a run that completed no chunk)")
    done, part = store.episodes_done(summary), ""
    if episodes is not None:
        a, b = episodes
        if summary.get("chunk", 1) != 1 or len(chunks) != done:
            raise ValueError(
                f"--episodes needs chunks of one episode ({len(chunks)} chunks, {done} episodes)"
            )
        if not 0 <= a < b <= done:
            raise ValueError(f"--episodes {a}:{b} is not within the run's {done} episodes")
        chunks, done, part = chunks[a:b], b - a, f" episodes {a + 1}-{b}"
    span = summary.get("seed_range")  # a seed slice (lapsrl_mjx/slices.py) ran seeds A..B-1 of the sweep's
    seeds, total = (span[1] - span[0] if span else int(summary["seeds"])), sum(chunks)
    steps = (summary.get("summary") or {}).get("env steps per seed")
    work, unit = (float(steps), "env steps/s") if steps is not None else (float(done), "seed-episodes/s")
    return {
        "run": f"{summary['sweep']}/{summary['variant']}"
        + (f" seeds {span[0]}:{span[1]}" if span else "")
        + part,
        "seeds": seeds,
        "iterations": done,
        "chunks": len(chunks),
        "chunk_s": (min(chunks), max(chunks)),
        "chunks_total_s": total,
        "compile_s_last_call": float(summary.get("compile_time_s") or 0.0),
        "wall_s_last_call": float(summary.get("wall_time_s") or 0.0),
        "rate": seeds * work / total,
        "unit": unit,
        "device": _device(summary, episodes or (0, done)),
    }


def _device(summary: dict, episodes: tuple[int, int]) -> str:
    """The card of the calls that ran those episodes; the last call's, said so, for a resumed run without."""
    calls = results.calls(summary)
    kind = (summary.get("device") or {}).get("device_kind", "?")
    if calls:
        a, b = episodes
        kinds = [c["device"].get("device_kind", "?") for c in calls if c["from"] < b and c["to"] > a]
        return " / ".join(dict.fromkeys(kinds)) or kind
    return f"{kind} (last call)" if summary.get("resumed_from") else kind


def _rate(x: float) -> str:
    return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("summaries", nargs="+", type=Path, help="summary.json files of finished runs")
    ap.add_argument(
        "--episodes", metavar="A:B", help="only the chunks of episodes A+1..B (one-episode chunks)"
    )
    args = ap.parse_args(argv)
    try:
        episodes = tuple(int(x) for x in args.episodes.split(":")) if args.episodes else None
        if episodes is not None and len(episodes) != 2:
            raise ValueError
    except ValueError:
        ap.error(f"--episodes takes A:B, two whole numbers (not {args.episodes!r})")
    print(
        "| run | device | seeds | iterations | chunks | chunk time (s) | sum of chunks (s) "
        "| compile, last call (s) | wall, last call (s) | aggregate rate |"
    )
    print("| --- |" + " --- |" * 9)
    for path in args.summaries:
        try:
            r = run_times(json.loads(path.read_text()), episodes)
        except (OSError, ValueError, KeyError) as e:
            raise SystemExit(f"{path}: {e}") from None
        lo, hi = r["chunk_s"]
        cells = [r["run"], r["device"], r["seeds"], r["iterations"], r["chunks"], f"{lo:.1f}-{hi:.1f}"]
        cells += [f"{r[k]:.1f}" for k in ("chunks_total_s", "compile_s_last_call", "wall_s_last_call")]
        print("| " + " | ".join(map(str, cells)) + f" | {_rate(r['rate'])} {r['unit']} |")


if __name__ == "__main__":
    main()
