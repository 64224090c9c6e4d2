"""The sweep-time estimate from benchmark rows (benchmarks.tools.sampler_time) on synthetic files."""

import json

import pytest

from benchmarks.tools import sampler_time as st

CHAIN_ROWS = {
    "device": "Some GPU",
    "rows": [
        {"chains": 50, "thin": 0, "us_per_step": 400.0},
        {"chains": 50, "thin": 16, "us_per_step": 120.0},
        {"chains": 200, "thin": 16, "us_per_step": 380.0},
    ],
}
BENCH_ROWS = {
    "device": {"device_kind": "Other GPU"},
    "rows": [
        {"mode": "vmap", "seeds": 50, "us_per_step": 150.0},
        {"mode": "group of 4 (3.5x alone)", "seeds": 50, "group_size": 4, "us_per_step": 525.0},
    ],
}


def test_spec_parsing():
    assert st.parse_spec("a.json") == (st.Path("a.json"), {}, 1)
    want = (st.Path("a.json"), {"chains": "50", "thin": "16"}, 4)
    assert st.parse_spec("a.json:chains=50,thin=16@4") == want
    with pytest.raises(ValueError, match="KEY=VALUE"):
        st.parse_spec("a.json:chains")
    with pytest.raises(ValueError, match="at least 1"):
        st.parse_spec("a.json:chains=50@0")


def test_the_one_matching_row_is_taken_and_others_refused():
    assert st.select_row(CHAIN_ROWS, {"chains": "50", "thin": "16"})["us_per_step"] == 120.0
    # numbers compare as numbers
    assert st.select_row(CHAIN_ROWS, {"chains": "200.0"})["us_per_step"] == 380.0
    with pytest.raises(ValueError, match="2 rows match"):
        st.select_row(CHAIN_ROWS, {"chains": "50"})
    with pytest.raises(ValueError, match="0 rows match"):
        st.select_row(CHAIN_ROWS, {"grad": "manual"})
    with pytest.raises(ValueError, match="no list of rows"):
        st.select_row({"device": "x"}, {})
    assert st.chains_of(st.select_row(BENCH_ROWS, {"group_size": "4"})) == 200
    assert st.device_name(BENCH_ROWS) == "Other GPU" and st.device_name(CHAIN_ROWS) == "Some GPU"


def test_main_prints_the_estimate(tmp_path, capsys):
    a, b = tmp_path / "chain.json", tmp_path / "bench.json"
    a.write_text(json.dumps(CHAIN_ROWS))
    b.write_text(json.dumps(BENCH_ROWS))
    st.main(["--episodes", "10", "--steps", "1000", f"{a}:chains=50,thin=16@4", f"{b}:mode=vmap", "250@1"])
    rows = [line.split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith("| ")][2:]
    # 4 runs x 10 x 1000 x 120 us = 4.8 s; 10 x 1000 x 150 us = 1.5 s; 10 x 1000 x 250 us = 2.5 s
    assert [(r[2], r[4], r[5]) for r in rows] == [("50", "4", "5"), ("50", "1", "2"), ("?", "1", "2")]
    assert st.estimate(120.0, 10, 1000, 4) == pytest.approx(4.8)
    with pytest.raises(SystemExit, match="2 rows match"):
        st.main([f"{a}:chains=50"])
