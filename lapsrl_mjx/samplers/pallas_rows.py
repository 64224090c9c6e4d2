"""SARAH-LD's minibatch steps as one Pallas kernel that keeps the chain in memory, not in registers.

The kernel of ``pallas_sarah.py`` holds the parameters, the previous parameters and SARAH's estimate
as loop carries: for the Reacher's 2x128 MLP about 62,000 floats a program, far beyond one SM's
registers, so Triton spills them and a step costs 2.6 times the XLA step (docs/performance.md). This
design (``pallas_sarah.inner(..., design="memory")``) keeps the three in the kernel's output buffers
and works on them piece by piece, so that what is live at any time is a few small tiles:

- the minibatch's rows run in chunks of ``rows`` (:data:`ROWS` by default, a power of two >= 16):
  for each chunk the forward pass of both points ``theta_k`` and ``theta_{k-1}``, then their backward
  passes, each layer's weight gradient added into an accumulator buffer
  (``sum_rows [grad f(theta_k) - grad f(theta_{k-1})]``);
- after the last chunk the update runs over each parameter block in tiles of :data:`TILE` rows:
  ``v <- v - acc + (theta_k - theta_{k-1}) / (prior_std^2 n)``, ``theta_{k-1} <- theta_k``,
  ``theta_k <- theta_k - eta v + sqrt(2 eta / n) eps``, the noise hashed from the step and each
  parameter's flat index as in ``pallas_sarah`` (:func:`pallas_sarah.counter_normal`), so both kernels
  and the XLA step with ``noise=counter_noise`` draw the same noise.

The buffers stay in the GPU's caches (a chain's padded state and accumulators are 332 KB; 50 chains' 17
MB fit in L2), so a step reads and writes them instead of spilling registers. It is the same chain as
``pallas_sarah``'s kernel to float32 rounding (``tests/test_pallas_sarah.py`` runs both designs); padded
rows and parameters stay zero in both. On an H100 its best setting (8 warps, 32 rows) takes 153.9 us a
step for 50 chains, 1.1 times the XLA step's time (the first design: 2.6 times, on an H200), so the XLA
step stays the sampler (docs/performance.md).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl

from lapsrl_mjx.samplers import pallas_sarah

ROWS = 32  # minibatch rows per chunk by default: the fastest of 16, 32 and 64 on an H100 (performance.md)
TILE = 16  # parameter rows per tile of the update


def _kernel(
    meta_ref, imeta_ref, seed_ref, x_ref, y_ref, w_ref, *refs, sizes, activation, precision, chunks, rows
):
    """One chain: ``imeta[1]`` minibatch steps from step ``imeta[0]``, the state in ``refs``' outputs."""
    layout = pallas_sarah._layout(sizes)
    nl = len(layout)
    nb = 2 * nl
    ins, outs, acc = refs[: 3 * nb], refs[3 * nb : 6 * nb], refs[6 * nb : 7 * nb]
    pos, prev, vel = outs[:nb], outs[nb : 2 * nb], outs[2 * nb :]
    eta, noise_scale, prior_pull, inv_var = (meta_ref[i] for i in range(4))
    first, count = imeta_ref[0], imeta_ref[1]
    seed0, seed1 = seed_ref[0], seed_ref[1]
    prec = pallas_sarah.PRECISIONS[precision]
    act = jnp.tanh if activation == "tanh" else (lambda z: jnp.maximum(z, 0.0))
    dact = (lambda h: 1.0 - h * h) if activation == "tanh" else (lambda h: (h > 0).astype(h.dtype))

    def dot(a, b):
        return jnp.dot(a, b, precision=prec, preferred_element_type=jnp.float32)

    for src, dst in zip(ins, outs, strict=True):
        dst[...] = src[...]

    def forward(params, x):
        hs = [x]
        for i in range(nl):
            z = dot(hs[-1], params[2 * i][...]) + params[2 * i + 1][...][None, :]
            hs.append(z if i == nl - 1 else act(z))
        return hs

    def accumulate(ref, value, sign, fresh):
        if fresh:
            ref[...] = value if sign > 0 else -value
        else:
            ref[...] = ref[...] + value if sign > 0 else ref[...] - value

    def chunk(j, c):
        x = x_ref[j, pl.ds(c * rows, rows), :]
        y = y_ref[j, pl.ds(c * rows, rows), :]
        w = w_ref[pl.ds(c * rows, rows)]
        for sign, params in ((1.0, pos), (-1.0, prev)):  # grad at theta_k, minus grad at theta_{k-1}
            hs = forward(params, x)
            d = (y - hs[-1]) * (w[:, None] * inv_var)
            for i in range(nl - 1, -1, -1):
                fresh = c == 0 and sign > 0
                accumulate(acc[2 * i], dot(hs[i].T, d), sign, fresh)
                accumulate(acc[2 * i + 1], jnp.sum(d, axis=0), sign, fresh)
                if i:
                    d = dot(d, params[2 * i][...].T) * dact(hs[i])

    def move(p_ref, q_ref, v_ref, a_ref, at, index, real, step):
        p, q = p_ref[at], q_ref[at]
        nv = v_ref[at] - a_ref[at] + (p - q) * prior_pull
        eps = jnp.where(real, pallas_sarah.counter_normal(seed0, seed1, step, index), 0.0)
        p_ref[at] = p - eta * nv + noise_scale * eps
        q_ref[at] = p
        v_ref[at] = nv

    def update(step):
        for li, layer in enumerate(layout):
            height = min(TILE, layer[2])
            w, b = 2 * li, 2 * li + 1
            for r0 in range(0, layer[2], height):  # the weight block in tiles of rows
                index, real = pallas_sarah._block_index(layer, False, r0, height)
                move(pos[w], prev[w], vel[w], acc[w], (pl.ds(r0, height), slice(None)), index, real, step)
            index, real = pallas_sarah._block_index(layer, True)
            move(pos[b], prev[b], vel[b], acc[b], (slice(None),), index, real, step)

    def body(j, carry):
        for c in range(chunks):
            chunk(j, c)
        update(first + j)
        return carry

    jax.lax.fori_loop(0, count, body, 0)


def block_call(sizes, activation, precision, interpret, num_warps, chunks, rows=ROWS):
    """``call(meta, imeta, seed, x, y, w, blocks) -> blocks``, ``pallas_sarah._block_call``'s form with
    the minibatch's rows padded to ``chunks * rows`` (:func:`padded_rows`)."""
    kernel = functools.partial(
        _kernel, sizes=sizes, activation=activation, precision=precision, chunks=chunks, rows=rows
    )

    def call(meta, imeta, seed, x, y, w, blocks):
        extra = {} if interpret else {"compiler_params": pallas_sarah._triton_params(num_warps)}
        shapes = [jax.ShapeDtypeStruct(b.shape, b.dtype) for b in blocks]
        nb = len(blocks) // 3
        out = pl.pallas_call(
            kernel,
            out_shape=shapes + shapes[:nb],  # the state, then the accumulators (scratch)
            interpret=interpret,
            name="sarah_ld_minibatch_steps_in_memory",
            **extra,
        )(meta, imeta, seed, x, y, w, *blocks)
        return out[: len(blocks)]

    return call


def padded_rows(batch: int, rows: int = ROWS) -> int:
    """Rows the kernel takes for a minibatch of ``batch``: whole chunks of ``rows``."""
    return -(-batch // rows) * rows
