"""SARAH-LD's minibatch steps on a 2x128 tanh MLP as one CUDA kernel (``cuda/sarah_mlp.cu``), through
XLA's FFI: up to ``block`` consecutive steps of every chain per launch, one thread block a chain.

The kernel runs the step of ``sarah_ld.py`` (the model of ``models/mlp_grad.py``: Gaussian likelihood of
std ``std``, isotropic Gaussian prior of std ``prior_std``) with the three 128-wide products on the
tensor cores (TF32 inputs, float32 accumulation). What it needs from XLA: the minibatch rows and the
Gaussian noise of its steps, drawn here with the XLA step's keys (``fold_in(key, 2k + 1)`` and
``fold_in(key, 2k)``), so a chain run with :func:`sample_options` is the XLA chain up to the products'
rounding. The chain's state is two parameter slots used in turn and ``v``, updated in place (the FFI
call aliases them to its outputs); under ``jax.vmap`` the call takes every chain at once (the chain
axis is the kernel's grid).

:func:`reference` is the kernel's contract in XLA (the same inputs, the same outputs): CPU tests drive
:func:`inner` with it (``benchmarks/tests/test_cuda_sarah.py``), and on a GPU the kernel is checked
against it. Building needs ``nvcc`` (the CUDA toolkit, on the machine that runs it) and jaxlib's FFI
headers; the library is cached under ``$LAPSRL_CUDA_CACHE`` (default ``~/.cache/lapsrl_mjx/cuda``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp

from benchmarks.kernels.pallas_sarah import MLPTarget
from lapsrl_mjx.data import buffer
from lapsrl_mjx.models import mlp_grad
from lapsrl_mjx.samplers import sarah_ld

SOURCE = Path(__file__).resolve().parent / "cuda" / "sarah_mlp.cu"
HIDDEN = 128
MAX_ROWS, MAX_IN, MAX_OUT = 128, 15, 8  # the kernel's static limits (sarah_mlp.cu)
_LOADED: dict[tuple[int, int, int], str] = {}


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


def build(in_dim: int, out_dim: int, rows: int, cache: Path | None = None) -> Path:
    """The kernel's shared library for these sizes (built with ``nvcc`` unless cached)."""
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


def register(in_dim: int, out_dim: int, rows: int) -> str:
    """The FFI target's name for these sizes, built and registered with XLA once a process."""
    sizes = (in_dim, out_dim, rows)
    if sizes not in _LOADED:
        lib = ctypes.cdll.LoadLibrary(str(build(*sizes)))
        name = f"lapsrl_sarah_mlp_steps_{in_dim}_{out_dim}_{rows}"
        jax.ffi.register_ffi_target(name, jax.ffi.pycapsule(lib.SarahMlpSteps), platform="CUDA")
        _LOADED[sizes] = name
    return _LOADED[sizes]


def cuda_steps(in_dim: int, out_dim: int, rows: int) -> Callable:
    """``fn(th0, th1, v, x, y, w, eps, scalars, count) -> (th0, th1, v)``: the kernel (:func:`reference`'s
    contract)."""
    name = register(in_dim, out_dim, rows)

    def fn(th0, th1, v, x, y, w, eps, scalars, count):
        shape = jax.ShapeDtypeStruct(th0.shape, th0.dtype)
        call = jax.ffi.ffi_call(
            name, (shape, shape, shape), vmap_method="broadcast_all", input_output_aliases={0: 0, 1: 1, 2: 2}
        )
        return call(th0, th1, v, x, y, w, eps, scalars, count.astype(jnp.int32))

    return fn


def reference(sizes, th0, th1, v, x, y, w, eps, scalars, count):
    """The kernel's contract in XLA, for one chain: ``min(count, U)`` steps from ``th0`` (the iterate)
    and ``th1`` (the previous one); step ``s`` uses rows ``x[s], y[s]`` (``[U, b_cap, in/out]``), their
    weights ``w [b_cap]`` and noise ``eps[s]``; ``scalars = (eta, noise_scale, 1/std^2, 1/(prior_std^2
    gamma))``. The new iterate overwrites the previous one's slot: after an odd number of steps ``th1``
    holds the iterate."""
    eta, noise_scale, inv_var, prior_pull = scalars
    std = jax.lax.rsqrt(inv_var)
    steps = jnp.minimum(count, eps.shape[0])

    def body(s, carry):
        cur, prv, vel = carry
        rows = jax.tree.map(lambda a: jax.lax.dynamic_index_in_dim(a, s, keepdims=False), (x, y))
        g = mlp_grad.gaussian_loglik_grad(
            jnp.stack([cur, prv]), *rows, w, sizes=sizes, std=std, precision="highest", signs=(1.0, -1.0)
        )
        vel = vel - g + (cur - prv) * prior_pull
        new = cur - eta * vel + noise_scale * jax.lax.dynamic_index_in_dim(eps, s, keepdims=False)
        return new, cur, vel

    cur, prv, vel = jax.lax.fori_loop(0, steps, body, (th0, th1, v))
    odd = steps % 2 == 1
    return jnp.where(odd, prv, cur), jnp.where(odd, cur, prv), vel


def inner(target: MLPTarget, *, block: int = 8, steps_fn: Callable | None = None) -> Callable:
    """``inner(key, state, ctx, end) -> State`` (``sarah_ld.sample(inner=...)``): the minibatch steps up to
    step ``end``, ``block`` a launch; ``steps_fn``: the kernel (default) or :func:`reference`'s form."""
    in_dim, out_dim = check_target(target)
    if not isinstance(block, int) or block < 1:
        raise ValueError(f"block must be an integer >= 1, got {block!r}")

    def one_block(key, state: sarah_ld.State, ctx: sarah_ld.Context, end) -> sarah_ld.State:
        b_cap = ctx.batch_w.shape[0]
        if b_cap > MAX_ROWS:
            raise ValueError(f"the CUDA kernel takes minibatches of at most {MAX_ROWS} rows, got {b_cap}")
        fn = steps_fn or cuda_steps(in_dim, out_dim, padded_rows(b_cap))
        steps = state.step + jnp.arange(block, dtype=jnp.int32)
        # the XLA step's draws: minibatch of step k from fold_in(key, 2k + 1), noise from fold_in(key, 2k)
        idx = jax.vmap(lambda k: buffer.uniform_indices(jax.random.fold_in(key, 2 * k + 1), ctx.n, b_cap))(
            steps
        )
        dtype = state.position.dtype
        eps = jax.vmap(
            lambda k: jax.random.normal(jax.random.fold_in(key, 2 * k), state.position.shape, dtype)
        )(steps)
        inv_var = 1.0 / jnp.square(jnp.asarray(target.std, dtype))
        prior_pull = 1.0 / (jnp.square(jnp.asarray(target.prior_std, dtype)) * ctx.gamma)
        scalars = jnp.stack([ctx.eta, ctx.noise_scale, inv_var, prior_pull]).astype(dtype)
        count = jnp.clip(end - state.step, 0, block)
        pos, prev, v = fn(
            state.position,
            state.previous,
            state.v,
            ctx.data["x"][idx],
            ctx.data["y"][idx],
            ctx.batch_w,
            eps,
            scalars,
            count,
        )
        odd = count % 2 == 1
        return sarah_ld.State(jnp.where(odd, prev, pos), jnp.where(odd, pos, prev), v, state.step + count)

    def run(key, state, ctx, end):
        return jax.lax.while_loop(lambda s: s.step < end, lambda s: one_block(key, s, ctx, end), state)

    return run


def sample_options(target: MLPTarget, **kwargs) -> dict:
    """``sarah_ld.sample``'s keyword arguments that run its minibatch steps in the kernel (:func:`inner`)."""
    return {"inner": inner(target, **kwargs)}
