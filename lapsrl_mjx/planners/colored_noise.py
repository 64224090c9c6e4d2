"""Gaussian noise with a power-law power spectrum, drawn on device with an FFT.

Timmer & Koenig (1995), as the ``colorednoise`` package (``powerlaw_psd_gaussian``, >= 2.1) that the
reference iCEM (Pinneri et al. 2020) samples with: one complex Gaussian Fourier coefficient per
non-negative frequency with standard deviation ``f ** (-beta / 2)``, the DC (and, for an even length, the
Nyquist) coefficient real, an inverse real FFT, divided by the standard deviation. Unlike ``colorednoise``
(whose ``sigma`` leaves out the DC term, a variance of about 1.3 for ``beta = 2``, 30 steps) ``sigma`` is
exact: every step has unit variance. The spectrum ``S(f) ~ f ** -beta`` runs along the LAST axis (``beta``
0 white, 1 pink, 2 brown); frequencies below ``fmin`` (at least ``1 / n``) take the cutoff's scale.
``beta`` and the length are static: the traced part is two normal draws and one ``irfft``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np


def spectrum_scale(beta: float, n: int, fmin: float = 0.0) -> tuple[np.ndarray, float]:
    """``(scale [n // 2 + 1], sigma)``: the std of the real and of the imaginary part of each rfft
    coefficient (before the DC / Nyquist corrections) for ``S(f) ~ f ** -beta`` over ``n >= 2`` steps with
    the cutoff ``fmin`` in ``[0, 0.5]`` (raised to ``1 / n``), and the std of the series it gives.
    """
    if n < 2:
        raise ValueError(f"colored noise needs at least 2 time steps, got {n}")
    if not 0.0 <= fmin <= 0.5:
        raise ValueError(f"fmin must lie in [0, 0.5], got {fmin}")
    f = np.fft.rfftfreq(n)
    fmin = max(fmin, 1.0 / n)
    cut = int(np.sum(f < fmin))  # frequencies below the cutoff take the cutoff's scale
    s = f.copy()
    if 0 < cut < len(s):
        s[:cut] = s[cut]
    scale = s ** (-beta / 2.0)
    # Exact std of every output step: each coefficient has E|X_k|^2 = 2 scale_k^2 after the corrections;
    # the inverse real FFT counts positive frequencies twice, DC and Nyquist (even n) once.
    weight = np.full(len(scale), 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    sigma = math.sqrt(float(np.sum(weight * 2.0 * scale**2))) / n
    return scale, sigma


def powerlaw_psd_gaussian(
    key: jax.Array, beta: float, shape: tuple[int, ...], fmin: float = 0.0, dtype=jnp.float32
) -> jax.Array:
    """Noise of ``shape`` whose entries are ``N(0, 1)``, their power spectrum along the last (time) axis
    ``~ f ** -beta``, the leading axes independent; ``beta``, ``shape`` and ``fmin`` (:func:`spectrum_scale`)
    are static."""
    shape = tuple(int(d) for d in shape)
    n = shape[-1]
    scale_np, sigma = spectrum_scale(float(beta), n, fmin)
    nf = scale_np.shape[0]
    scale = jnp.asarray(scale_np, dtype)
    key_re, key_im = jax.random.split(key)
    coef_shape = shape[:-1] + (nf,)
    re = jax.random.normal(key_re, coef_shape, dtype) * scale
    im = jax.random.normal(key_im, coef_shape, dtype) * scale
    # DC (and Nyquist, even n) are real: doubling their real part's variance keeps the power there.
    real_only = np.zeros(nf, bool)
    real_only[0] = True
    if n % 2 == 0:
        real_only[-1] = True
    real_only = jnp.asarray(real_only)
    im = jnp.where(real_only, 0.0, im)
    re = jnp.where(real_only, re * math.sqrt(2.0), re)
    y = jnp.fft.irfft(re + 1j * im, n=n, axis=-1)
    return (y / sigma).astype(dtype)
