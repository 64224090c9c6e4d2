"""Colored noise: spectrum slope -beta, unit variance, independence across leading axes."""

import jax
import numpy as np
import pytest

from lapsrl_mjx.planners.colored_noise import powerlaw_psd_gaussian, spectrum_scale


@pytest.mark.parametrize("n", [30, 31])
@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0, 3.0])
def test_spectrum_slope_and_unit_variance(beta, n):
    # 4000 series: the averaged periodogram's log-log slope over f > 0 came out within 0.002 of
    # -beta; the standard error of the variance estimate is about 0.004.
    y = np.asarray(jax.jit(lambda k: powerlaw_psd_gaussian(k, beta, (4000, n)))(jax.random.key(0)))
    psd = np.mean(np.abs(np.fft.rfft(y, axis=-1)) ** 2, axis=0)
    f = np.fft.rfftfreq(n)
    slope = np.polyfit(np.log(f[1:]), np.log(psd[1:]), 1)[0]
    assert abs(slope + beta) < 0.05, slope
    assert abs(y.var() - 1.0) < 0.03
    assert abs(y.mean()) < 0.1  # the low-frequency power makes the mean noisier for large beta


def test_leading_axes_independent_and_brown_noise_correlated_in_time():
    y = np.asarray(powerlaw_psd_gaussian(jax.random.key(1), 2.0, (3000, 2, 30)))
    corr_dims = np.corrcoef(y[:, 0, 10], y[:, 1, 10])[0, 1]
    corr_time = np.corrcoef(y[:, 0, 10], y[:, 0, 11])[0, 1]
    assert abs(corr_dims) < 0.06
    assert corr_time > 0.8  # neighbouring steps of brown noise move together


def test_spectrum_scale_rejects_bad_arguments():
    with pytest.raises(ValueError):
        spectrum_scale(2.0, 1)
    with pytest.raises(ValueError):
        spectrum_scale(2.0, 30, fmin=0.7)
