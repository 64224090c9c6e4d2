"""SARAH-LD's minibatch steps on an MLP as one Pallas kernel: many steps of one chain per launch.

The XLA step (``sarah_ld.py``) launches some forty small kernels per Langevin step. Here one program
per chain (a ``jax.vmap`` over chains gives the grid) runs up to ``block`` consecutive minibatch steps

    v      <- (1/B) sum_{i in I} [grad f_i(theta_k) - grad f_i(theta_{k-1})] + v
    theta  <- theta - eta v + sqrt(2 eta / n) eps

with the parameters, the previous parameters and the estimate ``v`` held as loop carries on chip, the
MLP's forward and backward pass for both points written out (as in ``models/mlp_grad.py``) and the
Gaussian noise ``eps`` drawn inside the kernel. The full-gradient step at each epoch's start and the
minibatch indices stay in XLA: :func:`inner` gathers the rows of a block's ``block`` minibatches
(drawn exactly as the XLA step draws them) and hands them to the kernel.

The model is fixed: an MLP with a Gaussian likelihood (``std``) and an isotropic Gaussian prior
(``prior_std``, any mean: only the difference of two prior gradients enters the step). Layers are
padded to powers of two, at least 16 (the GPU's matrix units); padded weights start and stay zero.

Noise: the kernel cannot call ``jax.random``; it hashes a counter instead. Entry ``i`` of the flat
parameter vector at step ``k`` gets ``threefry2x32(seed, (k, i))`` (:func:`threefry2x32`, the same
20-round function as JAX's default generator, checked against it in the tests) turned into a normal
by Box-Muller (:func:`counter_normal`); ``seed`` is two words drawn from the chain's key. The XLA
step draws the same noise with ``noise=counter_noise`` (``sarah_ld.build_kernel``), which makes the
two paths comparable: the same chain to float32 tolerance (``benchmarks/tests/test_pallas_sarah.py``).
Each
chain's key gives its own seed, so chains under ``vmap`` get different noise.

Two designs (``inner(design=...)``): ``"carries"``, the chain's state as the kernel loop's carries,
and ``"memory"``, the state in the kernel's output buffers worked on in small tiles (the section
below). On a GPU the kernel is compiled by Pallas's Triton backend; elsewhere it runs in Pallas's
interpret mode (slow, for tests). :func:`sample_options` gives the keyword arguments that make
``sarah_ld.sample`` run its minibatch steps here. Neither design is faster than the XLA step
(docs/performance.md), so the package's sampler does not offer them: ``benchmarks/studies/mlp_chain.py
--grad pallas`` times them.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl

from lapsrl_mjx.data import buffer
from lapsrl_mjx.models import mlp
from lapsrl_mjx.samplers import sarah_ld

ACTIVATIONS = ("tanh", "relu")
DESIGNS = ("carries", "memory")
PRECISIONS = {k: mlp.PRECISIONS[k] for k in ("default", "highest")}  # what its Triton dots take
MIN_PAD = 16  # smallest padded layer width (the GPU's matrix units take no less)
_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = 0x1BD11BDA


class MLPTarget(NamedTuple):
    """The posterior the kernel samples: an MLP, a Gaussian likelihood and an isotropic Gaussian prior.

    Attributes:
        sizes: static layer widths ``(in, hidden..., out)``; rows are ``{"x": [in], "y": [out]}``.
        activation: static, ``"tanh"`` or ``"relu"`` between layers (none after the last).
        std: the likelihood's standard deviation (may be traced).
        prior_std: the prior's standard deviation (may be traced).
    """

    sizes: tuple[int, ...]
    activation: str
    std: float | jax.Array
    prior_std: float | jax.Array


def _rotl(x: jax.Array, r: int) -> jax.Array:
    return (x << jnp.uint32(r)) | (x >> jnp.uint32(32 - r))


def threefry2x32(k0, k1, x0, x1) -> tuple[jax.Array, jax.Array]:
    """Threefry-2x32 with 20 rounds (Salmon et al. 2011), as JAX's default PRNG: uint32 in, uint32 out.

    Written with plain integer ops so that it runs inside a Pallas kernel; broadcasts its arguments.
    """
    ks = (k0, k1, k0 ^ k1 ^ jnp.uint32(_PARITY))
    x0, x1 = x0 + ks[0], x1 + ks[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x0 = x0 + x1
            x1 = _rotl(x1, r) ^ x0
        x0 = x0 + ks[(i + 1) % 3]
        x1 = x1 + ks[(i + 2) % 3] + jnp.uint32(i + 1)
    return x0, x1


def counter_normal(seed0, seed1, step, index) -> jax.Array:
    """Standard normals, one per entry of ``index`` (int32), at integer ``step``, from two seed words.

    Box-Muller of the two words of ``threefry2x32(seed, (step, index))``: a pure function of its
    arguments, the same inside the Pallas kernel and in XLA.
    """
    y0, y1 = threefry2x32(seed0, seed1, jnp.asarray(step).astype(jnp.uint32), index.astype(jnp.uint32))
    scale = 1.0 / (1 << 24)
    u0 = 1.0 - (y0 >> jnp.uint32(8)).astype(jnp.int32).astype(jnp.float32) * scale  # (0, 1]
    u1 = (y1 >> jnp.uint32(8)).astype(jnp.int32).astype(jnp.float32) * scale  # [0, 1)
    return jnp.sqrt(-2.0 * jnp.log(u0)) * jnp.cos((2.0 * math.pi) * u1)


def noise_seed(key: jax.Array) -> jax.Array:
    """The two uint32 seed words of a chain's noise, drawn from its key (any PRNG implementation)."""
    return jax.random.bits(key, (2,), jnp.uint32)


def counter_noise(key: jax.Array, step: jax.Array, shape: tuple[int, ...], dtype) -> jax.Array:
    """The kernel's noise in XLA: ``sarah_ld.build_kernel(noise=counter_noise)`` draws what it draws."""
    seed = noise_seed(key)
    size = math.prod(shape)
    index = jnp.arange(size, dtype=jnp.int32)
    return counter_normal(seed[0], seed[1], step, index).reshape(shape).astype(dtype)


def _padded(width: int) -> int:
    return max(MIN_PAD, pl.next_power_of_2(int(width)))


def _layout(sizes: Sequence[int]) -> list[tuple[int, int, int, int, int]]:
    """Per layer ``(fan_in, fan_out, padded_in, padded_out, offset of w in the flat vector)``."""
    out, at = [], 0
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
        out.append((fan_in, fan_out, _padded(fan_in), _padded(fan_out), at))
        at += fan_in * fan_out + fan_out
    return out


def to_blocks(flat: jax.Array, sizes: Sequence[int]) -> list[jax.Array]:
    """A flat parameter vector ``[d]`` -> ``[w_0, b_0, w_1, b_1, ...]``, each padded with zeros."""
    blocks = []
    for fan_in, fan_out, pin, pout, at in _layout(sizes):
        w = flat[at : at + fan_in * fan_out].reshape(fan_in, fan_out)
        b = flat[at + fan_in * fan_out : at + fan_in * fan_out + fan_out]
        blocks += [jnp.pad(w, ((0, pin - fan_in), (0, pout - fan_out))), jnp.pad(b, (0, pout - fan_out))]
    return blocks


def from_blocks(blocks: Sequence[jax.Array], sizes: Sequence[int]) -> jax.Array:
    """The inverse of :func:`to_blocks`."""
    parts = []
    for i, (fan_in, fan_out, *_rest) in enumerate(_layout(sizes)):
        parts += [blocks[2 * i][:fan_in, :fan_out].reshape(-1), blocks[2 * i + 1][:fan_out]]
    return jnp.concatenate(parts)


def _block_index(layer, is_bias: bool, r0: int = 0, height: int | None = None) -> tuple[jax.Array, jax.Array]:
    """The flat index of each entry of a padded block and whether it is a real parameter; for a weight
    block, of its rows ``r0 .. r0 + height`` only (default: all)."""
    fan_in, fan_out, pin, pout, at = layer
    col = jnp.arange(pout, dtype=jnp.int32)
    if is_bias:
        return at + fan_in * fan_out + col, col < fan_out
    row = r0 + jnp.arange(pin if height is None else height, dtype=jnp.int32)
    index = at + row[:, None] * fan_out + col[None, :]
    return index, (row[:, None] < fan_in) & (col[None, :] < fan_out)


def _kernel(meta_ref, imeta_ref, seed_ref, x_ref, y_ref, w_ref, *refs, sizes, activation, precision):
    """One chain: ``imeta[1]`` minibatch steps from step ``imeta[0]`` (see the module docstring)."""
    layout = _layout(sizes)
    nb = 2 * len(layout)
    ins, outs = refs[: 3 * nb], refs[3 * nb :]
    eta, noise_scale, prior_pull, inv_var = (meta_ref[i] for i in range(4))
    first, count = imeta_ref[0], imeta_ref[1]
    seed0, seed1 = seed_ref[0], seed_ref[1]
    weights = w_ref[...]
    prec = PRECISIONS[precision]
    act = jnp.tanh if activation == "tanh" else (lambda z: jnp.maximum(z, 0.0))
    dact = (lambda h: 1.0 - h * h) if activation == "tanh" else (lambda h: (h > 0).astype(h.dtype))

    def dot(a, b):
        return jnp.dot(a, b, precision=prec, preferred_element_type=jnp.float32)

    def loglik_grad(params, x, y):  # sum_b w_b grad log N(y_b; mlp(x_b), std^2), padded blocks
        hs = [x]
        for i in range(len(layout)):
            z = dot(hs[-1], params[2 * i]) + params[2 * i + 1][None, :]
            hs.append(z if i == len(layout) - 1 else act(z))
        d = (y - hs[-1]) * (weights[:, None] * inv_var)
        grads = [None] * nb
        for i in range(len(layout) - 1, -1, -1):
            grads[2 * i + 1] = jnp.sum(d, axis=0)
            grads[2 * i] = dot(hs[i].T, d)
            if i:
                d = dot(d, params[2 * i].T) * dact(hs[i])
        return grads

    masks = [_block_index(layer, is_bias) for layer in layout for is_bias in (False, True)]

    def body(j, carry):
        pos, prev, v = carry
        x, y = x_ref[j], y_ref[j]
        g_pos, g_prev = loglik_grad(pos, x, y), loglik_grad(prev, x, y)
        step = first + j
        new_pos, new_v = [], []
        for p, q, vv, gp, gq, (index, real) in zip(pos, prev, v, g_pos, g_prev, masks, strict=True):
            nv = vv - (gp - gq) + (p - q) * prior_pull
            eps = jnp.where(real, counter_normal(seed0, seed1, step, index), 0.0)
            new_pos.append(p - eta * nv + noise_scale * eps)
            new_v.append(nv)
        return new_pos, list(pos), new_v

    start = tuple([r[...] for r in ins[i * nb : (i + 1) * nb]] for i in range(3))
    pos, prev, v = jax.lax.fori_loop(0, count, body, start)
    for ref, value in zip(outs, [*pos, *prev, *v], strict=True):
        ref[...] = value


def _block_call(sizes, activation, precision, interpret, num_warps):
    kernel = functools.partial(_kernel, sizes=sizes, activation=activation, precision=precision)

    def call(meta, imeta, seed, x, y, w, blocks):
        extra = {} if interpret else {"compiler_params": _triton_params(num_warps)}
        return pl.pallas_call(
            kernel,
            out_shape=[jax.ShapeDtypeStruct(b.shape, b.dtype) for b in blocks],
            interpret=interpret,
            name="sarah_ld_minibatch_steps",
            **extra,
        )(meta, imeta, seed, x, y, w, *blocks)

    return call


def _triton_params(num_warps: int):
    from jax.experimental.pallas import triton as pl_triton

    return pl_triton.CompilerParams(num_warps=num_warps, num_stages=1)


# ----------------------------------------------------------------------------- design "memory"
# The chain in memory, not in registers. The first design's kernel holds the parameters, the previous
# parameters and SARAH's estimate as loop carries: for the Reacher's 2x128 MLP about 62,000 floats a
# program, far beyond one SM's registers, so Triton spills them and a step costs 2.6 times the XLA step
# (docs/performance.md). This design (``inner(..., design="memory")``) keeps the three in the kernel's
# output buffers and works on them piece by piece, so that what is live at any time is a few small tiles:
#
# - the minibatch's rows run in chunks of ``rows`` (:data:`ROWS` by default, a power of two >= 16):
#   for each chunk the forward pass of both points ``theta_k`` and ``theta_{k-1}``, then their backward
#   passes, each layer's weight gradient added into an accumulator buffer
#   (``sum_rows [grad f(theta_k) - grad f(theta_{k-1})]``);
# - after the last chunk the update runs over each parameter block in tiles of :data:`TILE` rows:
#   ``v <- v - acc + (theta_k - theta_{k-1}) / (prior_std^2 n)``, ``theta_{k-1} <- theta_k``,
#   ``theta_k <- theta_k - eta v + sqrt(2 eta / n) eps``, the noise hashed from the step and each
#   parameter's flat index as in the first design (:func:`counter_normal`), so both kernels
#   and the XLA step with ``noise=counter_noise`` draw the same noise.
#
# The buffers stay in the GPU's caches (a chain's padded state and accumulators are 332 KB; 50 chains' 17
# MB fit in L2), so a step reads and writes them instead of spilling registers. It is the same chain as
# the first design's to float32 rounding (``benchmarks/tests/test_pallas_sarah.py`` runs both); padded
# rows and parameters stay zero in both. On an H100 its best setting (8 warps, 32 rows) takes 153.9 us a
# step for 50 chains, 1.1 times the XLA step's time (the first design: 2.6 times, on an H200), so the XLA
# step stays the sampler (docs/performance.md).

ROWS = 32  # minibatch rows per chunk by default: the fastest of 16, 32 and 64 on an H100 (performance.md)
TILE = 16  # parameter rows per tile of the update


def _memory_kernel(
    meta_ref, imeta_ref, seed_ref, x_ref, y_ref, w_ref, *refs, sizes, activation, precision, chunks, rows
):
    """One chain: ``imeta[1]`` minibatch steps from step ``imeta[0]``, the state in ``refs``' outputs."""
    layout = _layout(sizes)
    nl = len(layout)
    nb = 2 * nl
    ins, outs, acc = refs[: 3 * nb], refs[3 * nb : 6 * nb], refs[6 * nb : 7 * nb]
    pos, prev, vel = outs[:nb], outs[nb : 2 * nb], outs[2 * nb :]
    eta, noise_scale, prior_pull, inv_var = (meta_ref[i] for i in range(4))
    first, count = imeta_ref[0], imeta_ref[1]
    seed0, seed1 = seed_ref[0], seed_ref[1]
    prec = PRECISIONS[precision]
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
        eps = jnp.where(real, counter_normal(seed0, seed1, step, index), 0.0)
        p_ref[at] = p - eta * nv + noise_scale * eps
        q_ref[at] = p
        v_ref[at] = nv

    def update(step):
        for li, layer in enumerate(layout):
            height = min(TILE, layer[2])
            w, b = 2 * li, 2 * li + 1
            for r0 in range(0, layer[2], height):  # the weight block in tiles of rows
                index, real = _block_index(layer, False, r0, height)
                move(pos[w], prev[w], vel[w], acc[w], (pl.ds(r0, height), slice(None)), index, real, step)
            index, real = _block_index(layer, True)
            move(pos[b], prev[b], vel[b], acc[b], (slice(None),), index, real, step)

    def body(j, carry):
        for c in range(chunks):
            chunk(j, c)
        update(first + j)
        return carry

    jax.lax.fori_loop(0, count, body, 0)


def _memory_block_call(sizes, activation, precision, interpret, num_warps, chunks, rows=ROWS):
    """``call(meta, imeta, seed, x, y, w, blocks) -> blocks``, :func:`_block_call`'s form with
    the minibatch's rows padded to ``chunks * rows`` (:func:`padded_rows`)."""
    kernel = functools.partial(
        _memory_kernel, sizes=sizes, activation=activation, precision=precision, chunks=chunks, rows=rows
    )

    def call(meta, imeta, seed, x, y, w, blocks):
        extra = {} if interpret else {"compiler_params": _triton_params(num_warps)}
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


def inner(
    target: MLPTarget,
    *,
    block: int = 32,
    precision: str = "highest",
    interpret: bool | None = None,
    num_warps: int = 8,
    design: str = "carries",
    rows: int = 32,
) -> Callable:
    """``inner(key, state, ctx, end) -> State``: minibatch steps up to step ``end``, ``block`` a launch.

    The form ``sarah_ld.sample(inner=...)`` takes (with ``noise=counter_noise``: :func:`sample_options`).

    Args:
        target: the model and its prior (:class:`MLPTarget`).
        block: static, at most this many steps per launch (its minibatch rows are gathered first).
        precision: ``"highest"`` (float32) or ``"default"`` (TF32 on GPUs that have it) for the
            matrix products.
        interpret: run in Pallas's interpret mode; ``None``: unless the default backend is a GPU.
        num_warps: Triton's warps per program (GPU only); 8 was the fastest of 4, 8 and 16 on an H200
            (docs/performance.md).
        design: ``"carries"`` (the chain's state as the kernel loop's carries) or ``"memory"`` (the
            state in the kernel's buffers, worked on in small tiles); the same chain to float32 rounding.
        rows: design ``"memory"``: minibatch rows per chunk, a power of two >= 16 (32 was the fastest
            of 16, 32 and 64 on an H100).
    """
    sizes = tuple(int(s) for s in target.sizes)
    if len(sizes) < 2 or min(sizes) < 1:
        raise ValueError(f"an MLP needs at least two positive layer sizes, got {sizes}")
    if target.activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {ACTIVATIONS}, got {target.activation!r}")
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {tuple(PRECISIONS)}, got {precision!r}")
    if not isinstance(block, int) or block < 1:
        raise ValueError(f"block must be an integer >= 1, got {block!r}")
    if design not in DESIGNS:
        raise ValueError(f"design must be one of {DESIGNS}, got {design!r}")
    if not isinstance(rows, int) or rows < MIN_PAD or rows & (rows - 1):
        raise ValueError(f"rows must be a power of two >= {MIN_PAD}, got {rows!r}")
    interpret = jax.default_backend() != "gpu" if interpret is None else bool(interpret)
    pin, pout = _padded(sizes[0]), _padded(sizes[-1])

    def one_block(key, state: sarah_ld.State, ctx: sarah_ld.Context, end) -> sarah_ld.State:
        b_cap = ctx.batch_w.shape[0]
        if design == "carries":
            bp = _padded(b_cap)
            call = _block_call(sizes, target.activation, precision, interpret, num_warps)
        else:
            bp = padded_rows(b_cap, rows)
            call = _memory_block_call(
                sizes, target.activation, precision, interpret, num_warps, bp // rows, rows
            )
        steps = state.step + jnp.arange(block, dtype=jnp.int32)
        # the XLA step's minibatch of step k: fold_in(key, 2k + 1)
        draw = lambda k: buffer.uniform_indices(jax.random.fold_in(key, 2 * k + 1), ctx.n, b_cap)  # noqa: E731
        idx = jax.vmap(draw)(steps)
        x = jnp.pad(ctx.data["x"][idx], ((0, 0), (0, bp - b_cap), (0, pin - sizes[0])))
        y = jnp.pad(ctx.data["y"][idx], ((0, 0), (0, bp - b_cap), (0, pout - sizes[-1])))
        w = jnp.pad(ctx.batch_w, (0, bp - b_cap))
        dtype = state.position.dtype
        inv_var = jnp.asarray(1.0, dtype) / jnp.square(jnp.asarray(target.std, dtype))
        prior_pull = 1.0 / (jnp.square(jnp.asarray(target.prior_std, dtype)) * ctx.gamma)
        meta = jnp.stack([ctx.eta, ctx.noise_scale, prior_pull, inv_var]).astype(dtype)
        count = jnp.minimum(end - state.step, block)
        imeta = jnp.stack([state.step, count]).astype(jnp.int32)
        blocks = [b for flat in state[:3] for b in to_blocks(flat, sizes)]
        out = call(meta, imeta, noise_seed(key), x, y, w, blocks)
        nb = len(out) // 3
        pos, prev, v = (from_blocks(out[i * nb : (i + 1) * nb], sizes) for i in range(3))
        return sarah_ld.State(pos, prev, v, state.step + count)

    def run(key, state, ctx, end):
        return jax.lax.while_loop(lambda s: s.step < end, lambda s: one_block(key, s, ctx, end), state)

    return run


def sample_options(target: MLPTarget, **kwargs) -> dict:
    """``sarah_ld.sample``'s keyword arguments for the kernel: ``inner`` and its noise (:func:`inner`)."""
    return {"inner": inner(target, **kwargs), "noise": counter_noise}
