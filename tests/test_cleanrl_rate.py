"""benchmarks/studies/cleanrl_rate.py: the training rate from CleanRL-style cumulative SPS prints."""

import importlib.util
import json
import re

import pytest
from conftest import ROOT

_spec = importlib.util.spec_from_file_location(
    "cleanrl_rate", ROOT / "benchmarks" / "studies" / "cleanrl_rate.py"
)
cleanrl_rate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cleanrl_rate)


def _log(random_rate: float, train_rate: float, total: int = 32_000, starts: int = 25_000) -> str:
    """The stdout CleanRL's TD3 would print: episode lines, then cumulative SPS every 100 training steps."""
    lines = ["some warning", "global_step=49, episodic_return=[-40.8]"]
    for step in range(starts + 1, total):
        if step % 50 == 49:
            lines.append(f"global_step={step}, episodic_return=[-11.5]")
        if step % 100 == 0:
            elapsed = starts / random_rate + (step - starts) / train_rate
            lines.append(f"SPS: {int(step / elapsed)}")
    return "\n".join(lines)


def test_recovers_the_training_rate_not_the_cumulative_one():
    points = cleanrl_rate.sps_points(_log(5000.0, 150.0))
    assert points[0][0] == 25_100 and points[-1][0] == 31_900 and len(points) == 69
    rate, s1, s2 = cleanrl_rate.training_rate(points, skip=10)
    assert (s1, s2) == (26_100, 31_900)
    assert rate == pytest.approx(150.0, rel=0.01)
    assert points[-1][1] > 600  # the last cumulative print overstates the training rate fourfold


def test_cli_prints_the_ratio_and_refuses_a_log_without_prints(tmp_path, capsys):
    log = tmp_path / "td3.txt"
    log.write_text(_log(5000.0, 200.0))
    ours = tmp_path / "speed.json"
    ours.write_text(json.dumps({"device_kind": "X", "rows": [{"seeds": 50, "env_steps_per_s": 30_000.0}]}))
    cleanrl_rate.main([str(log), "--ours", str(ours)])
    out = capsys.readouterr().out
    ratio = float(re.search(r"\| 50 \| 30,000 \| ([0-9.]+)x \|", out).group(1))
    assert ratio == pytest.approx(150.0, rel=0.01)  # 30,000 / 200 (int() in the prints: 0.1% off)
    log.write_text("global_step=49, episodic_return=[-40.8]\n")
    with pytest.raises(SystemExit, match="need at least 12 SPS prints, found 0"):
        cleanrl_rate.main([str(log)])
