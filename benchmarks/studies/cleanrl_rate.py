"""CleanRL TD3's training rate from its stdout, and our vmapped TD3's speed-up over it.

CleanRL's `td3_continuous_action.py` prints `SPS: <int(global_step / elapsed)>` at every global step that
is a multiple of 100 after learning starts (25,000 random steps by default), so each print is cumulative
and includes the fast random steps. The rate of the training phase is the slope between two prints:
(s2 - s1) / (s2 / sps2 - s1 / sps1). With `--ours` (a `benchmarks/studies/rl_speed.py` JSON measured on the
same card) it prints, per seed count, our aggregate env steps/s and its ratio to that rate.

    python benchmarks/studies/cleanrl_rate.py docs/results/gpu/cleanrl_td3.txt \\
        --ours docs/results/gpu/td3_speed.json
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

SPS = re.compile(r"^SPS:\s*(\d+)\s*$")


def sps_points(text: str, learning_starts: int = 25_000) -> list[tuple[int, int]]:
    """(global step, SPS) of every SPS print, in order (the steps are 100 apart after learning starts)."""
    values = [int(m.group(1)) for m in map(SPS.match, text.splitlines()) if m]
    first = (learning_starts // 100 + 1) * 100  # the first multiple of 100 above learning_starts
    return [(first + 100 * i, v) for i, v in enumerate(values)]


def training_rate(points: list[tuple[int, int]], skip: int = 0) -> tuple[float, int, int]:
    """(env steps/s between the print after `skip` and the last one, first step, last step)."""
    if len(points) < skip + 2:
        raise ValueError(f"need at least {skip + 2} SPS prints, found {len(points)}")
    (s1, r1), (s2, r2) = points[skip], points[-1]
    return (s2 - s1) / (s2 / r2 - s1 / r1), s1, s2


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log", type=Path, help="CleanRL TD3's stdout")
    ap.add_argument(
        "--learning-starts", type=int, default=25_000, help="its --learning-starts (default 25000)"
    )
    ap.add_argument("--skip", type=int, default=10, help="SPS prints to leave out at the start (warm-up)")
    ap.add_argument("--ours", type=Path, help="a benchmarks/studies/rl_speed.py JSON from the same card")
    args = ap.parse_args(argv)
    points = sps_points(args.log.read_text(errors="replace"), args.learning_starts)
    try:
        rate, s1, s2 = training_rate(points, args.skip)
    except ValueError as e:
        raise SystemExit(f"{args.log}: {e}") from None
    print(
        f"CleanRL TD3 ({args.log}): {rate:,.1f} training env steps/s between global steps {s1} and {s2} "
        f"({len(points)} SPS prints, the first {args.skip} left out)"
    )
    if args.ours:
        bench = json.loads(args.ours.read_text())
        print(f"ours ({args.ours}, {bench.get('device_kind', '?')}):")
        print("| seeds | env steps/s (all seeds) | ratio to CleanRL |")
        print("| --- | --- | --- |")
        for row in bench["rows"]:
            print(
                f"| {row['seeds']} | {row['env_steps_per_s']:,.0f} | {row['env_steps_per_s'] / rate:.1f}x |"
            )


if __name__ == "__main__":
    main()
