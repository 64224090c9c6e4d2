"""Gaussian noise with a power-law power spectrum, drawn on device with an FFT.

The algorithm is Timmer & Koenig (1995), "On generating power law noise", as used by the
``colorednoise`` package (``powerlaw_psd_gaussian``, version >= 2.1) that the reference iCEM
(Pinneri et al. 2020) samples its action sequences with: draw one complex Gaussian Fourier
coefficient per non-negative frequency with standard deviation ``f ** (-beta / 2)``, make the DC
(and, for an even length, the Nyquist) coefficient real, transform back with an inverse real FFT
and divide by the theoretical standard deviation so that every time step has unit variance.

One deliberate difference from ``colorednoise``: its normalising ``sigma`` leaves out the DC term
(and, since 2.1, under-counts the Nyquist term), so its output variance is above one (about 1.3 for
``beta = 2`` and 30 steps). Here ``sigma`` is the exact standard deviation, so the marginal variance
is 1 and iCEM's ``std`` is the samples' actual standard deviation. The spectrum's shape is the same.

The spectrum follows ``S(f) ~ f ** -beta`` along the LAST axis; all other axes are independent.
``beta = 0`` is white noise, ``1`` pink, ``2`` brown (red). Frequencies below ``fmin`` (at least the
lowest resolvable frequency ``1 / n``) get the scale of the cutoff frequency, so the DC component
has the scale of ``1 / n``.

Everything that depends on ``beta`` and the length is computed once in numpy at trace time (both
are static), so the traced part is two normal draws and one ``irfft`` of fixed shape.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np


def spectrum_scale(beta: float, n: int, fmin: float = 0.0) -> tuple[np.ndarray, float]:
    """Amplitude scale per rfft frequency and the normalising standard deviation.

    Args:
        beta: spectral exponent, ``S(f) ~ f ** -beta``.
        n: number of time steps (``>= 2``).
        fmin: low-frequency cutoff in ``[0, 0.5]`` (relative to a unit sampling rate); it is raised
            to ``1 / n``, the lowest resolvable frequency.

    Returns:
        ``(scale, sigma)``: ``scale`` of shape ``[n // 2 + 1]`` (standard deviation of the real and
        of the imaginary part of each Fourier coefficient before the DC / Nyquist corrections) and
        the standard deviation of the resulting time series, by which the output is divided.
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
    # Exact standard deviation of the output at every time step. After the corrections in
    # ``powerlaw_psd_gaussian`` every coefficient has E|X_k|^2 = 2 scale_k^2; the inverse real FFT
    # counts the positive frequencies twice (their conjugates), DC and the Nyquist term (even n) once.
    weight = np.full(len(scale), 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    sigma = math.sqrt(float(np.sum(weight * 2.0 * scale**2))) / n
    return scale, sigma


def powerlaw_psd_gaussian(
    key: jax.Array, beta: float, shape: tuple[int, ...], fmin: float = 0.0, dtype=jnp.float32
) -> jax.Array:
    """Unit-variance Gaussian noise whose power spectrum along the last axis is ``~ f ** -beta``.

    Args:
        key: PRNG key.
        beta: spectral exponent (static Python float).
        shape: output shape; the last axis is time (static, its length ``>= 2``).
        fmin: low-frequency cutoff, see :func:`spectrum_scale`.
        dtype: real output dtype.

    Returns:
        Array of ``shape``; every entry has marginal distribution ``N(0, 1)`` and independent series
        along the leading axes.
    """
    shape = tuple(int(d) for d in shape)
    n = shape[-1]
    scale_np, sigma = spectrum_scale(float(beta), n, fmin)
    nf = scale_np.shape[0]
    scale = jnp.asarray(scale_np, dtype)
    key_re, key_im = jax.random.split(key)
    coef_shape = shape[:-1] + (nf,)
    re = jax.random.normal(key_re, coef_shape, dtype) * scale
    im = jax.random.normal(key_im, coef_shape, dtype) * scale
    # The DC coefficient (and the Nyquist one for even n) of a real series is real; doubling the
    # variance of its real part keeps the power at that frequency (colorednoise 2.1's fix).
    real_only = np.zeros(nf, bool)
    real_only[0] = True
    if n % 2 == 0:
        real_only[-1] = True
    real_only = jnp.asarray(real_only)
    im = jnp.where(real_only, 0.0, im)
    re = jnp.where(real_only, re * math.sqrt(2.0), re)
    y = jnp.fft.irfft(re + 1j * im, n=n, axis=-1)
    return (y / sigma).astype(dtype)
