"""SARAH-LD's minibatch steps on a 2x128 tanh MLP as one CUDA kernel (``cuda/sarah_mlp.cu``), through
XLA's FFI: up to ``block`` consecutive steps of every chain per launch, one thread block a chain, or a
cluster of two while every chain's pair fits the card at once (``SARAH_CLUSTER``, ``SARAH_ONE_BLOCK``: the
build macros that force either).

The kernel runs the step of ``sarah_ld.py`` (the model of ``models/mlp_grad.py``: Gaussian likelihood of
std ``std``, isotropic Gaussian prior of std ``prior_std``) with the three 128-wide products on the
tensor cores (TF32 inputs, float32 accumulation). What it needs from XLA: the minibatch rows of its
steps, drawn here with the XLA step's keys (``fold_in(key, 2k + 1)``). Its Gaussian noise it draws
itself: Philox4x32-10 of (parameter, step) under two seed words of the chain's key, four normals a
counter (:func:`kernel_noise` is the same noise in XLA). :func:`sample_options` gives the XLA steps of
the chain (every epoch's full-gradient step) that noise too, so the chain is the XLA chain with
``noise=`` :func:`noise` up to the products' rounding. The chain's state is two parameter slots used in
turn (a launch ends with the iterate in the first) and ``v``, updated in place (the FFI call aliases
them to its outputs); under ``jax.vmap`` the call takes every chain at once (the chain axis is the
kernel's grid), and the launches go on while any chain has steps left, with no select of the chains'
state (vmap's rule for a loop whose condition differs across chains).

:func:`full_gradient` (``sarah_ld.sample(loglik_grad=...)``, ``sample_options(full=True)``) takes the
epochs' full gradients into the kernel too: its second entry (``sarah_mlp_grad``) runs one point through
a chain's rows in chunks of 96, skipping chunks whose rows all weigh nothing; :func:`grad_reference` is
its contract.

:func:`reference` is the kernel's contract in XLA (the same inputs, the same outputs): CPU tests drive
:func:`inner` with it (``benchmarks/tests/test_cuda_sarah.py``), and on a GPU the kernel is checked
against it. Building needs ``nvcc`` (the CUDA toolkit, on the machine that runs it) and jaxlib's FFI
headers; the library is cached under ``$LAPSRL_CUDA_CACHE`` (default ``~/.cache/lapsrl_mjx/cuda``).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.kernels.pallas_sarah import MLPTarget, noise_seed
from lapsrl_mjx.data import buffer
from lapsrl_mjx.models import mlp_grad
from lapsrl_mjx.samplers import sarah_ld

SOURCE = Path(__file__).resolve().parent / "cuda" / "sarah_mlp.cu"
HIDDEN = 128
MAX_ROWS, MAX_IN, MAX_OUT = 96, 15, 8  # the kernel's static limits (sarah_mlp.cu)
_LOADED: dict[tuple, tuple[str, ctypes.CDLL]] = {}


def padded_rows(b_cap: int) -> int:
    """The kernel's rows for a minibatch cap of ``b_cap``: a multiple of 16."""
    return -(-int(b_cap) // 16) * 16


def check_target(target: MLPTarget) -> tuple[int, int]:
    """``(in, out)`` of a target the kernel runs, else ``ValueError``."""
    sizes = tuple(int(s) for s in target.sizes)
    if len(sizes) != 4 or sizes[1:3] != (HIDDEN, HIDDEN):
        raise ValueError(f"the CUDA kernel runs MLPs (in, {HIDDEN}, {HIDDEN}, out), got {sizes}")
    if not (1 <= sizes[0] <= MAX_IN and 1 <= sizes[3] <= MAX_OUT):
        raise ValueError(f"the CUDA kernel takes at most {MAX_IN} inputs and {MAX_OUT} outputs, got {sizes}")
    if target.activation != "tanh":
        raise ValueError(f"the CUDA kernel's activation is tanh, got {target.activation!r}")
    return sizes[0], sizes[3]


_PHILOX_M = (0xD2511F53, 0xCD9E8D57)
_PHILOX_W = (0x9E3779B9, 0xBB67AE85)


def _mulhilo(m: int, x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The high and low words of the 64-bit product ``m * x`` (uint32 ``x``), in 16-bit halves (no x64)."""
    u16 = jnp.uint32(0xFFFF)
    m1, m0 = jnp.uint32(m >> 16), jnp.uint32(m & 0xFFFF)
    x1, x0 = x >> 16, x & u16
    low, mid_a, mid_b = m0 * x0, m1 * x0, m0 * x1
    carry = ((low >> 16) + (mid_a & u16) + (mid_b & u16)) >> 16
    return m1 * x1 + (mid_a >> 16) + (mid_b >> 16) + carry, jnp.uint32(m) * x


def philox(c0, c1, k0, k1, c2=0, c3=0) -> tuple[jax.Array, ...]:
    """Philox4x32-10 of the counter ``(c0, c1, c2, c3)`` under the key ``(k0, k1)`` (uint32, broadcast;
    the kernel's counters are ``(parameter, step, 0, 0)``)."""
    words = (
        jnp.asarray(np.uint32(a) if isinstance(a, int) else a).astype(jnp.uint32)
        for a in (c0, c1, c2, c3, k0, k1)
    )
    c0, c1, c2, c3, k0, k1 = jnp.broadcast_arrays(*words)
    for _ in range(10):
        hi0, lo0 = _mulhilo(_PHILOX_M[0], c0)
        hi1, lo1 = _mulhilo(_PHILOX_M[1], c2)
        c0, c1, c2, c3 = hi1 ^ c1 ^ k0, lo1, hi0 ^ c3 ^ k1, lo0
        k0, k1 = k0 + jnp.uint32(_PHILOX_W[0]), k1 + jnp.uint32(_PHILOX_W[1])
    return c0, c1, c2, c3


def _box_muller(a: jax.Array, b: jax.Array) -> tuple[jax.Array, jax.Array]:
    scale = 1.0 / (1 << 24)
    u1 = 1.0 - (a >> 8).astype(jnp.float32) * scale  # (0, 1]
    u2 = (b >> 8).astype(jnp.float32) * scale  # [0, 1)
    r = jnp.sqrt(-2.0 * jnp.log(u1))
    angle = (2.0 * np.pi) * u2 - np.pi  # in [-pi, pi), as the kernel's
    return r * jnp.cos(angle), r * jnp.sin(angle)


@functools.cache
def noise_layout(in_dim: int, out_dim: int) -> tuple[np.ndarray, np.ndarray]:
    """``(anchor, slot)`` of every parameter: its normal is normal ``slot`` of the four that Philox of the
    counter ``(anchor, step)`` gives. A layer's ``[in][out]`` matrix (W1 with b1 as its last row, W2, W3)
    groups the entries ``(r, c), (r, c + 1), (r + 8, c), (r + 8, c + 1)`` (``r mod 16 < 8``, ``c`` even),
    b2 the entries ``u, u + 1, u + 8, u + 9``, b3 has one counter an entry: the kernel's threads' tiles."""
    anchors, slots, at = [], [], 0
    for rows, cols in ((in_dim + 1, HIDDEN), (HIDDEN, HIDDEN), (HIDDEN, 0), (HIDDEN, out_dim)):
        if cols == 0:  # b2, as a vector
            u = np.arange(rows)
            up = (u % 16) >= 8
            anchors.append(at + ((u - 8 * up) & ~1))
            slots.append(2 * up + (u & 1))
            at += rows
            continue
        r, c = np.divmod(np.arange(rows * cols), cols)
        up = (r % 16) >= 8
        anchors.append(at + (r - 8 * up) * cols + (c & ~1))
        slots.append(2 * up + (c & 1))
        at += rows * cols
    anchors.append(at + np.arange(out_dim))  # b3
    slots.append(np.zeros(out_dim, np.int64))
    return np.concatenate(anchors).astype(np.int32), np.concatenate(slots).astype(np.int32)


def counter_normals(anchor, slot, seed: jax.Array, step: jax.Array) -> jax.Array:
    """Normal ``slot`` (0-3) of the four that Philox of the counter ``(anchor, step)`` under the seed words
    ``seed`` (uint32 ``[2]``) gives, for every entry of ``anchor`` and ``slot``."""
    words = philox(anchor, step, seed[0], seed[1])
    z = jnp.stack([*_box_muller(*words[:2]), *_box_muller(*words[2:])], axis=-1)
    return jnp.take_along_axis(z, jnp.asarray(slot)[..., None], axis=-1)[..., 0]


def kernel_noise(in_dim: int, out_dim: int, seed: jax.Array, step: jax.Array) -> jax.Array:
    """The kernel's normals at ``step`` for the seed words ``seed`` (uint32 ``[2]``): ``[parameters]``."""
    anchor, slot = noise_layout(in_dim, out_dim)
    return counter_normals(anchor, slot, seed, step)


def noise(target: MLPTarget) -> Callable:
    """``sarah_ld.sample(noise=...)``: the kernel's noise in the XLA steps (the seed from the chain's key)."""
    in_dim, out_dim = check_target(target)

    def draw(key, step, shape, dtype):
        return kernel_noise(in_dim, out_dim, noise_seed(key), step).reshape(shape).astype(dtype)

    return draw


def build(
    in_dim: int, out_dim: int, rows: int, cache: Path | None = None, defines: tuple[str, ...] = ()
) -> Path:
    """The kernel's shared library for these sizes (built with ``nvcc`` unless cached); ``defines``:
    extra macros (``SARAH_PROF``: the phase clocks of block 0, read with :func:`profile_counters`)."""
    if rows % 16 or not 16 <= rows <= MAX_ROWS:
        raise ValueError(f"rows must be a multiple of 16 in [16, {MAX_ROWS}], got {rows}")
    nvcc = shutil.which("nvcc") or "/usr/local/cuda/bin/nvcc"
    if not Path(nvcc).exists():
        raise RuntimeError("the CUDA kernel needs nvcc (the CUDA toolkit) on the PATH")
    flags = [
        "-O3",
        "-arch=sm_90a",
        "-std=c++17",
        "--shared",
        "-Xcompiler",
        "-fPIC",
        f"-DIN_DIM={in_dim}",
        f"-DOUT_DIM={out_dim}",
        f"-DROWS={rows}",
        f"-I{jax.ffi.include_dir()}",
        *(f"-D{d}" for d in defines),
    ]
    tag = hashlib.sha256(SOURCE.read_bytes() + " ".join(flags).encode()).hexdigest()[:16]
    cache = Path(cache or os.environ.get("LAPSRL_CUDA_CACHE", Path.home() / ".cache/lapsrl_mjx/cuda"))
    lib = cache / f"sarah_mlp_{in_dim}_{out_dim}_{rows}_{tag}.so"
    if not lib.exists():
        cache.mkdir(parents=True, exist_ok=True)
        tmp = lib.with_suffix(f".{os.getpid()}.tmp")
        subprocess.run([nvcc, *flags, str(SOURCE), "-o", str(tmp)], check=True)
        tmp.replace(lib)
    return lib


def register(in_dim: int, out_dim: int, rows: int, defines: tuple[str, ...] = ()) -> str:
    """The FFI target's name for these sizes, built and registered with XLA once a process."""
    key = (in_dim, out_dim, rows, tuple(defines))
    if key not in _LOADED:
        lib = ctypes.cdll.LoadLibrary(str(build(in_dim, out_dim, rows, defines=tuple(defines))))
        name = "_".join(["lapsrl_sarah_mlp_steps", str(in_dim), str(out_dim), str(rows), *defines]).lower()
        jax.ffi.register_ffi_target(name, jax.ffi.pycapsule(lib.SarahMlpSteps), platform="CUDA")
        jax.ffi.register_ffi_target(name + "_grad", jax.ffi.pycapsule(lib.SarahMlpGrad), platform="CUDA")
        _LOADED[key] = (name, lib)
    return _LOADED[key][0]


def profile_counters(
    in_dim: int, out_dim: int, rows: int, defines: tuple[str, ...] = ("SARAH_PROF",)
) -> list[int]:
    """The ``SARAH_PROF`` build's counters (clock cycles a phase, summed; the last: steps), reset after
    reading; the device must be idle."""
    lib = _LOADED[(in_dim, out_dim, rows, tuple(defines))][1]
    out = (ctypes.c_ulonglong * 32)()
    err = lib.sarah_prof_read(out, 1)
    if err:
        raise RuntimeError(f"sarah_prof_read: CUDA error {err}")
    return list(out)


def cuda_steps(in_dim: int, out_dim: int, rows: int, defines: tuple[str, ...] = ()) -> Callable:
    """``fn(th0, th1, v, x, y, w, seed, scalars, count) -> (th0, th1, v)``: the kernel (:func:`reference`'s
    contract)."""
    name = register(in_dim, out_dim, rows, defines)

    def fn(th0, th1, v, x, y, w, seed, scalars, count):
        shape = jax.ShapeDtypeStruct(th0.shape, th0.dtype)
        call = jax.ffi.ffi_call(
            name, (shape, shape, shape), vmap_method="broadcast_all", input_output_aliases={0: 0, 1: 1, 2: 2}
        )
        return call(th0, th1, v, x, y, w, seed.astype(jnp.uint32), scalars, count.astype(jnp.int32))

    return fn


def cuda_grad(in_dim: int, out_dim: int, rows: int = MAX_ROWS) -> Callable:
    """``fn(theta, x, y, w, inv_var) -> grad``: the kernel's full gradient (:func:`grad_reference`'s
    contract), the rows in chunks of ``rows``."""
    name = register(in_dim, out_dim, rows) + "_grad"

    def fn(theta, x, y, w, inv_var):
        call = jax.ffi.ffi_call(
            name, jax.ShapeDtypeStruct(theta.shape, theta.dtype), vmap_method="broadcast_all"
        )
        return call(theta, x, y, w, jnp.asarray(inv_var, theta.dtype).reshape(()))

    return fn


def grad_reference(sizes, theta, x, y, w, inv_var):
    """The full gradient's contract in XLA, for one point: the gradient of ``sum_r w_r log N(y_r | f(x_r),
    1 / inv_var)`` at ``theta`` (``[D]``; rows ``x [N, in]``, ``y [N, out]``, ``w [N]``)."""
    std = jax.lax.rsqrt(jnp.asarray(inv_var, theta.dtype))
    return mlp_grad.gaussian_loglik_grad(theta[None], x, y, w, sizes=sizes, std=std, precision="highest")[0]


def full_gradient(target: MLPTarget, *, grad_fn: Callable | None = None, splits: int = 1) -> Callable:
    """``sarah_ld.sample(loglik_grad=...)``: the epochs' full gradients in the kernel (``grad_fn``: the
    kernel, default, or :func:`grad_reference`'s form), a launch for every chain's block of rows; with
    ``splits`` > 1 a chain's rows are cut into that many parts (zero weights pad the last), a thread block
    each, and their gradients summed (more of the card's multiprocessors at few chains)."""
    in_dim, out_dim = check_target(target)
    if not isinstance(splits, int) or splits < 1:
        raise ValueError(f"splits must be an integer >= 1, got {splits!r}")

    def loglik_grad(flats, rows, weights):
        fn = grad_fn or cuda_grad(in_dim, out_dim)
        inv_var = 1.0 / jnp.square(jnp.asarray(target.std, flats.dtype))
        x, y, w = rows["x"], rows["y"], weights.astype(flats.dtype)
        if splits > 1:
            pad = -x.shape[0] % splits
            x, y, w = (jnp.pad(a, [(0, pad)] + [(0, 0)] * (a.ndim - 1)) for a in (x, y, w))
            x, y, w = (a.reshape(splits, -1, *a.shape[1:]) for a in (x, y, w))
            one = jax.vmap(fn, in_axes=(None, 0, 0, 0, None))
            return jnp.stack([one(f, x, y, w, inv_var).sum(axis=0) for f in flats])
        return jnp.stack([fn(f, x, y, w, inv_var) for f in flats])

    return loglik_grad


def reference(sizes, th0, th1, v, x, y, w, seed, scalars, count):
    """The kernel's contract in XLA, for one chain: ``min(count, U)`` steps from ``th0`` (the iterate)
    and ``th1`` (the previous one); step ``s`` uses rows ``x[s], y[s]`` (``[U, b_cap, in/out]``), their
    weights ``w [b_cap]`` and the noise :func:`kernel_noise` of ``seed[:2]`` at step ``seed[2] + s``
    (uint32 ``[3]``); ``scalars = (eta, noise_scale, 1/std^2, 1/(prior_std^2 gamma))``. Returns the
    iterate and the previous one in the slots they came in (``th0``, ``th1``), and ``v``."""
    eta, noise_scale, inv_var, prior_pull = scalars
    std = jax.lax.rsqrt(inv_var)
    steps = jnp.minimum(count, x.shape[0])
    seed = jnp.asarray(seed).astype(jnp.uint32)

    def body(s, carry):
        cur, prv, vel = carry
        rows = jax.tree.map(lambda a: jax.lax.dynamic_index_in_dim(a, s, keepdims=False), (x, y))
        g = mlp_grad.gaussian_loglik_grad(
            jnp.stack([cur, prv]), *rows, w, sizes=sizes, std=std, precision="highest", signs=(1.0, -1.0)
        )
        vel = vel - g + (cur - prv) * prior_pull
        eps = kernel_noise(sizes[0], sizes[-1], seed[:2], seed[2] + s.astype(jnp.uint32))
        new = cur - eta * vel + noise_scale * eps
        return new, cur, vel

    return jax.lax.fori_loop(0, steps, body, (th0, th1, v))


def inner(
    target: MLPTarget,
    *,
    block: int = 8,
    steps_fn: Callable | None = None,
    defines: tuple[str, ...] = (),
) -> Callable:
    """``inner(key, state, ctx, end) -> State`` (``sarah_ld.sample(inner=...)``): the minibatch steps up to
    step ``end``, ``block`` a launch; ``steps_fn``: the kernel (default, built with the macros ``defines``)
    or :func:`reference`'s form."""
    in_dim, out_dim = check_target(target)
    if not isinstance(block, int) or block < 1:
        raise ValueError(f"block must be an integer >= 1, got {block!r}")

    def one_block(key, state: sarah_ld.State, ctx: sarah_ld.Context, end, stds) -> sarah_ld.State:
        b_cap = ctx.batch_w.shape[0]
        if b_cap > MAX_ROWS:
            raise ValueError(f"the CUDA kernel takes minibatches of at most {MAX_ROWS} rows, got {b_cap}")
        fn = steps_fn or cuda_steps(in_dim, out_dim, padded_rows(b_cap), tuple(defines))
        steps = state.step + jnp.arange(block, dtype=jnp.int32)
        # the XLA step's minibatches: step k's from fold_in(key, 2k + 1); the noise's seed words from the key
        idx = jax.vmap(lambda k: buffer.uniform_indices(jax.random.fold_in(key, 2 * k + 1), ctx.n, b_cap))(
            steps
        )
        dtype = state.position.dtype
        seed = jnp.concatenate([noise_seed(key), state.step[None].astype(jnp.uint32)])
        inv_var = 1.0 / jnp.square(stds[0].astype(dtype))
        prior_pull = 1.0 / (jnp.square(stds[1].astype(dtype)) * ctx.gamma)
        scalars = jnp.stack([ctx.eta, ctx.noise_scale, inv_var, prior_pull]).astype(dtype)
        count = jnp.clip(end - state.step, 0, block)
        pos, prev, v = fn(
            state.position,
            state.previous,
            state.v,
            ctx.data["x"][idx],
            ctx.data["y"][idx],
            ctx.batch_w,
            seed,
            scalars,
            count,
        )
        return sarah_ld.State(pos, prev, v, state.step + count)

    # the stds are arguments, not constants of the loops: a custom_vmap function may not close over values
    # that a vmap batches (a group's variants trace the likelihood std)
    @jax.custom_batching.custom_vmap
    def run(key, state, ctx, end, stds):
        return jax.lax.while_loop(lambda s: s.step < end, lambda s: one_block(key, s, ctx, end, stds), state)

    @run.def_vmap
    def run_chains(axis_size, in_batched, key, state, ctx, end, stds):
        # vmapped, a loop while any chain has steps left, without the select of every chain's state that
        # vmap's rule for a batched condition adds: a launch leaves a chain with no steps left unchanged
        axes = jax.tree.map(lambda b: 0 if b else None, tuple(in_batched[i] for i in (0, 2, 3, 4)))
        state = jax.tree.map(
            lambda a, b: a if b else jnp.broadcast_to(a, (axis_size, *a.shape)), state, in_batched[1]
        )
        block_all = jax.vmap(one_block, in_axes=(axes[0], 0, *axes[1:]))
        left = jax.vmap(lambda s, e: s.step < e, in_axes=(0, axes[2]))
        state = jax.lax.while_loop(
            lambda s: jnp.any(left(s, end)), lambda s: block_all(key, s, ctx, end, stds), state
        )
        return state, jax.tree.map(lambda _: True, state)

    def run_steps(key, state, ctx, end):
        return run(key, state, ctx, end, jnp.stack([jnp.asarray(target.std), jnp.asarray(target.prior_std)]))

    return run_steps


def sample_options(
    target: MLPTarget, *, full: bool = False, grad_fn: Callable | None = None, splits: int = 1, **kwargs
) -> dict:
    """``sarah_ld.sample``'s keyword arguments that run its minibatch steps in the kernel (:func:`inner`;
    ``kwargs``: its ``block``, ``steps_fn`` and ``defines``) and give its other steps the kernel's noise
    (:func:`noise`); with ``full``, its full gradients too (:func:`full_gradient`, ``grad_fn``), and with
    ``splits`` > 1 each as one launch of the whole buffer in that many parts a chain (``grad_block``
    None: at 50 chains 5 parts took the step from 60.0 to 50.5 us on an H100, docs/performance.md)."""
    if splits != 1 and not full:
        raise ValueError(f"splits ({splits}) cut the kernel's full gradient: give full=True")
    options = {"inner": inner(target, **kwargs), "noise": noise(target)}
    if full:
        options["loglik_grad"] = full_gradient(target, grad_fn=grad_fn, splits=splits)
        if splits > 1:
            options["grad_block"] = None
    return options
