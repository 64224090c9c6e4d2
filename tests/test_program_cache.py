"""The runner keeps its compiled chunk programs for the process's next runs: a second run of the same
program is not traced again, gives the same results, and another config or chunk length is another
program."""

import numpy as np
from conftest import ROOT

from lapsrl_mjx import programs, runner, sweeps
from lapsrl_mjx.experiments import bandit

SMALL = ["episodes=4", "chunk=2", "max_steps=100"]


def _counting_experiment():
    """The bandit, with an episode that counts how often it is traced."""
    traces = []

    def episode(carry, cfg):
        traces.append(cfg)  # runs at trace time only
        return bandit.EXPERIMENT.episode(carry, cfg)

    return bandit.EXPERIMENT._replace(episode=episode), traces


def _cfg(*more):
    return sweeps.load(ROOT / "sweeps/bandit.toml", [*SMALL, *more], only=["lapsrl_gaussian"]).variants[
        "lapsrl_gaussian"
    ]


def _run(exp, cfg, tmp_path=None, **kw):
    kw = {"seeds": 2, "base_seed": 3, "episodes": 4, "chunk": 2, "ckpt_dir": tmp_path, **kw}
    return runner.run_variant(exp, cfg, **kw)


def test_a_second_run_reuses_the_program_and_matches(tmp_path):
    exp, traces = _counting_experiment()
    ref = _run(exp, _cfg()).metrics
    assert len(traces) == 1
    part = _run(exp, _cfg(), tmp_path / "ck", stop_after_chunks=1)
    resumed = _run(exp, _cfg(), tmp_path / "ck", resume=True)
    assert len(traces) == 1, "the same program was traced again"
    assert part.metrics["regret"].shape == (2, 2) and resumed.resumed_from == 2
    for k in ref:
        np.testing.assert_array_equal(resumed.metrics[k], ref[k], err_msg=k)


def test_another_config_chunk_or_seed_count_is_another_program():
    exp, traces = _counting_experiment()
    ref = _run(exp, _cfg()).metrics
    other = _run(exp, _cfg("arm1_mean=0.3")).metrics
    assert len(traces) == 2
    assert not np.array_equal(other["regret"], ref["regret"])
    _run(exp, _cfg(), chunk=4)  # a chunk of 4 episodes
    _run(exp, _cfg(), seeds=3)  # another carry shape
    assert len(traces) == 4


def test_forget_programs_traces_again():
    exp, traces = _counting_experiment()
    _run(exp, _cfg())
    programs.forget()
    _run(exp, _cfg())
    assert len(traces) == 2
