"""Algorithm 3 step size / steps and Algorithm 2 tolerance against hand-computed values."""

import math

import numpy as np
import pytest

from lapsrl_mjx.samplers import schedule


def test_step_size_first_branch():
    # alpha=100, L=2, n=16, d=3, eps=10: first = 100/(16*sqrt2*4*64) = 0.0172633...,
    # second = 3*100*10/(320*3*4*16) = 0.1953125 -> first binds
    eta = schedule.step_size(100.0, 2.0, 16, 3, 10.0)
    assert float(eta) == pytest.approx(100 / (16 * math.sqrt(2) * 4 * 64), rel=1e-6)
    assert float(eta) == pytest.approx(0.017263, rel=1e-4)


def test_step_size_second_branch():
    # alpha=50, L=1, n=100, d=10, eps=0.01: first = 50/(16*sqrt2*1000) = 2.2097e-3,
    # second = 3*50*0.01/(320*10*100) = 4.6875e-6 -> second binds
    eta = schedule.step_size(50.0, 1.0, 100, 10, 0.01)
    assert float(eta) == pytest.approx(4.6875e-6, rel=1e-6)


def test_num_steps_and_log_term():
    # k = n / (alpha eta) * log(2 KL / eps): n=100, alpha=200, eta=1e-3, KL=5, eps=0.1 -> 500 * log(100)
    k = schedule.num_steps(100, 200.0, 1e-3, math.log(2 * 5.0 / 0.1))
    assert float(k) == pytest.approx(500 * math.log(100.0), rel=1e-5)


def test_lapsrl_tolerance():
    # eps_l = g / (l Delta^2): g=3, l=4, Delta=2 -> 3/16
    assert float(schedule.lapsrl_tolerance(4, 3.0, 2.0)) == pytest.approx(3 / 16)
    assert float(schedule.lapsrl_tolerance(0, 3.0, 2.0)) == pytest.approx(3 / 4)  # l floored at 1


def test_practical_schedule_paper_cartpole_choices():
    # alpha = 100 n, L = alpha / n = 100, log term = n, eps large so the first branch binds:
    # eta = 100 n / (16 sqrt2 100^2 n^1.5) = 1 / (1600 sqrt2 sqrt n); k = n / (100 n eta) * n = 16 sqrt2 n^1.5
    n = 400
    eta, k = schedule.Schedule(alpha_per_n=100.0, eps=1e6)(n, 20, 1)
    assert float(eta) == pytest.approx(1 / (1600 * math.sqrt(2) * 20), rel=1e-5)
    assert float(k) == pytest.approx(16 * math.sqrt(2) * n**1.5, rel=1e-4)


def test_schedule_options():
    s = schedule.Schedule(alpha_per_n=2.0, L=3.0, log_term=5.0, eps=0.5)
    eta, k = s(50, 4, 7)
    alpha = 100.0
    want_eta = min(alpha / (16 * math.sqrt(2) * 9 * 50**1.5), 3 * alpha * 0.5 / (320 * 4 * 9 * 50))
    assert float(eta) == pytest.approx(want_eta, rel=1e-5)
    assert float(k) == pytest.approx(50 / (alpha * want_eta) * 5.0, rel=1e-5)
    eta_f, k_f = schedule.Schedule(alpha_per_n=2.0, fixed_steps=150000)(50, 4, 7)
    assert float(k_f) == 150000.0
    # Algorithm 2 tolerance used when eps is None: it shrinks with the episode index
    e1, _ = schedule.Schedule(alpha_per_n=1.0, g=1.0, delta_max=1.0)(10_000, 100, 1)
    e9, _ = schedule.Schedule(alpha_per_n=1.0, g=1.0, delta_max=1.0)(10_000, 100, 9)
    np.testing.assert_allclose(float(e1) / float(e9), 9.0, rtol=1e-5)


def test_traced_eps_takes_algorithm2_where_nan_and_a_bad_word_is_refused():
    from lapsrl_mjx import settings

    s = schedule.Schedule(eps=schedule.ALGORITHM2, g=3.0, delta_max=2.0)
    assert float(s.tolerance(4)) == pytest.approx(3 / 16)
    assert schedule.Schedule(eps=0.5).tolerance(4) == 0.5
    # a group's traced eps: NaN (the word) gives Algorithm 2's tolerance, a number itself
    group = settings.with_unchecked(s, {"eps": np.array([np.nan, 0.5], np.float32)})
    np.testing.assert_allclose(group.tolerance(4), [3 / 16, 0.5], rtol=1e-6)
    assert settings.traced_value(s, "eps") != settings.traced_value(s, "eps")  # NaN
    assert settings.traced_value(schedule.Schedule(eps=2), "eps") == 2.0
    with pytest.raises(settings.SettingError, match="eps"):
        schedule.Schedule(eps="algorithm3")
