"""``lapsrl-mjx run`` with the CUDA kernel's rounding emulated in the XLA sampler's gradients, on any backend:
a check of whether the kernel's arithmetic, rather than its other random numbers, moves a run's statistics.

The model-based agents' sampler takes the hand-written gradient (``models/mlp_grad.py``, float32 products)
with every matrix product's operands rounded to TF32 (round to nearest, ties away: the kernel's
``cvt.rna.tf32``), the thin layers' too (the kernel runs them on the tensor cores, the first layer's bias
as a column of ones), and tanh's output rounded the same (the scale of ``tanh.approx.f32``'s error). The
noise and the minibatches are the XLA step's, so a seed's run pairs with ``lapsrl-mjx run``'s of the same
sweep: on the CPU both runs sample with the same random numbers. Compare them with ``reacher_cuda compare``.
``--tanh-scale S`` multiplies tanh's output by ``S`` before its rounding: with ``1 - 2^-11`` every
activation is shrunk by ``tanh.approx.f32``'s error bound, one sign for all (a bias, where rounding is not).

    python3 -m benchmarks.studies.kernel_rounding run sweeps/reacher.toml \\
        --variants beyond_paper_fitted_std --set episodes=2 --seed-range 0:32 --out results/rounding

``kernel_rounding contract`` prints the emulation's errors against the kernel's contract on the inputs
``cuda_sarah_check.py`` gives the kernel's on, to set beside them.
"""

from __future__ import annotations

import argparse
import sys
import types
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from lapsrl_mjx import cli  # noqa: E402
from lapsrl_mjx.agents import model_based  # noqa: E402
from lapsrl_mjx.models import mlp, mlp_grad  # noqa: E402

HIGHEST = jax.lax.Precision.HIGHEST


def tf32(a: jax.Array) -> jax.Array:
    """``a`` (float32) rounded to TF32's 10 mantissa bits, to nearest with ties away from zero."""
    bits = jax.lax.bitcast_convert_type(a.astype(jnp.float32), jnp.uint32)
    return jax.lax.bitcast_convert_type((bits + jnp.uint32(0x1000)) & jnp.uint32(0xFFFFE000), jnp.float32)


def _forward(h, w, precision, thin):
    return jnp.einsum("pbi,pio->pbo", tf32(h), tf32(w), precision=HIGHEST)


def _backward(d, w, precision, thin):
    return jnp.einsum("pbo,pio->pbi", tf32(d), tf32(w), precision=HIGHEST)


def _weight_grad(h, d, precision, thin, over_points):
    spec = "pbi,pbo->io" if over_points else "pbi,pbo->pio"
    return jnp.einsum(spec, tf32(h), tf32(d), precision=HIGHEST)


def emulate(tanh_scale: float = 1.0) -> None:
    """Point ``mlp_grad``'s products and tanh (its output times ``tanh_scale``) at the rounded ones (its
    module only: the model's own forward, which the NLL, the planner and the model error use, keeps
    float32), and the agents' sampler at ``mlp_grad``'s gradients on every backend."""
    mlp_grad._forward, mlp_grad._backward, mlp_grad._weight_grad = _forward, _backward, _weight_grad
    tanh = jnp.tanh if tanh_scale == 1.0 else lambda z: jnp.tanh(z) * tanh_scale
    rounded = {**mlp.ACTIVATIONS, "tanh": lambda z: tf32(tanh(z))}
    mlp_grad.mlp = types.SimpleNamespace(ACTIVATIONS=rounded, dot_precision=mlp.dot_precision)

    def options(cfg, spec) -> dict:
        sizes, m = spec.sizes(cfg.model), cfg.model
        return {
            "loglik_grad": mlp_grad.loglik_grad_fn(sizes, cfg.likelihood_std, m.activation, "highest"),
            "loglik_grad_difference": mlp_grad.loglik_grad_fn(
                sizes, cfg.likelihood_std, m.activation, "highest", signs=(1.0, -1.0)
            ),
        }

    model_based.kernel_options = options


def contract_errors(steps=(1, 8), tanh_scale: float = 1.0) -> list[dict]:
    """The emulation's errors against the kernel's contract (``cuda_sarah.reference`` at float32) on
    ``cuda_sarah_check``'s random inputs, as that script gives the kernel's: ``v``'s and the move's
    relative errors after each of ``steps``. Leaves the emulation on."""
    import functools

    from benchmarks.kernels import cuda_sarah
    from benchmarks.studies import cuda_sarah_check

    chains = 4
    inputs = cuda_sarah_check.random_inputs(jax.random.key(0), chains, max(steps), 50)

    def run(count):  # a new function each time: traced afresh, through the products of the moment
        chain = jax.vmap(functools.partial(cuda_sarah.reference, cuda_sarah_check.SIZES))
        return jax.jit(chain)(*inputs, jnp.full((chains,), count, jnp.int32))

    want = {k: run(k) for k in steps}
    emulate(tanh_scale)
    return [{"steps": k, **cuda_sarah_check.contract_errors(run(k), want[k], inputs[0])} for k in steps]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["contract"]:  # the emulation's errors, beside cuda_sarah_check.py's of the kernel
        print("| steps | v rel. err | move rel. err |\n| --- | --- | --- |")
        for r in contract_errors():
            print(f"| {r['steps']} | {r['v']:.2e} | {r['move']:.2e} |")
        return 0
    own = argparse.ArgumentParser(prog="kernel_rounding", add_help=False, allow_abbrev=False)
    own.add_argument("--tanh-scale", type=float, default=1.0)
    mine, argv = own.parse_known_args(argv)
    if not argv or argv[0] != "run" or not 0.5 <= mine.tanh_scale <= 1.5:
        print(
            "usage: kernel_rounding.py run SWEEP [--tanh-scale S in [0.5, 1.5]] [lapsrl-mjx run's options]",
            file=sys.stderr,
        )
        return 2
    emulate(mine.tanh_scale)
    return cli.main(argv)


if __name__ == "__main__":
    sys.exit(main())
