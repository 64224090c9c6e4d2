"""Multilayer perceptrons as plain pytrees: one definition for the Reacher dynamics model, TD3 and PPO.

A network is a tuple of :class:`Dense` layers; :func:`apply` runs it on one input vector (callers
vmap over batches). Initialisers are chosen per use:

* ``"torch"``: PyTorch's ``nn.Linear`` default, weights and biases ``U(-1/sqrt(fan_in), 1/sqrt(fan_in))``
  (what CleanRL's TD3 networks start from);
* ``"orthogonal"``: orthogonal weights with a gain per layer, zero biases (CleanRL's PPO ``layer_init``);
* ``"normal"``: every weight and bias ``N(0, std^2)`` (a Gaussian prior draw, the Reacher model's).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp

ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "tanh": jnp.tanh,
    "relu": jax.nn.relu,
    "silu": jax.nn.silu,
    "elu": jax.nn.elu,
}


# Matrix-product precision by name: "default" leaves it to XLA (float32 on the CPU, TF32 may run on a GPU);
# "highest" is float32; "tf32" one pass on TF32 tensor cores on a GPU, float32 on the CPU (which has none).
PRECISIONS = {
    "default": jax.lax.Precision.DEFAULT,
    "highest": jax.lax.Precision.HIGHEST,
    "tf32": jax.lax.DotAlgorithmPreset.TF32_TF32_F32,
}


def dot_precision(name: str, backend: str | None = None):
    """The ``precision=`` of ``jnp.matmul`` for :data:`PRECISIONS`'s ``name`` on ``backend`` (``None``: the
    one that traces): ``"tf32"`` is float32 (``HIGHEST``) on the CPU."""
    if name not in PRECISIONS:
        raise ValueError(f"precision must be one of {tuple(PRECISIONS)}, got {name!r}")
    if name == "tf32" and (backend or jax.default_backend()) == "cpu":
        return jax.lax.Precision.HIGHEST
    return PRECISIONS[name]


class Dense(NamedTuple):
    w: jax.Array  # [fan_in, fan_out]
    b: jax.Array  # [fan_out]


Params = tuple[Dense, ...]


def init(
    key: jax.Array,
    sizes: Sequence[int],
    scheme: str = "torch",
    *,
    gains: Sequence[float] | None = None,
    std: float = 1.0,
    dtype=jnp.float32,
) -> Params:
    """A network of ``len(sizes) - 1`` :class:`Dense` layers of widths ``sizes`` ``(in, hidden..., out)``;
    ``scheme`` as in the module docstring, with per-layer ``gains`` for ``"orthogonal"`` (default
    ``sqrt(2)``) and ``std`` for ``"normal"``."""
    sizes = tuple(int(s) for s in sizes)
    if len(sizes) < 2 or min(sizes) < 1:
        raise ValueError(f"an MLP needs at least two positive layer sizes, got {sizes}")
    if scheme not in ("torch", "orthogonal", "normal"):
        raise ValueError(f"unknown MLP init scheme {scheme!r}")
    nlayers = len(sizes) - 1
    if gains is None:
        gains = (2.0**0.5,) * nlayers
    if len(gains) != nlayers:
        raise ValueError(f"{len(gains)} gains for {nlayers} layers")
    layers = []
    for i, (k, fan_in, fan_out) in enumerate(
        zip(jax.random.split(key, nlayers), sizes[:-1], sizes[1:], strict=True)
    ):
        kw, kb = jax.random.split(k)
        if scheme == "torch":
            bound = 1.0 / fan_in**0.5
            w = jax.random.uniform(kw, (fan_in, fan_out), dtype, -bound, bound)
            b = jax.random.uniform(kb, (fan_out,), dtype, -bound, bound)
        elif scheme == "orthogonal":
            w = jax.nn.initializers.orthogonal(gains[i])(kw, (fan_in, fan_out), dtype)
            b = jnp.zeros((fan_out,), dtype)
        else:
            w = std * jax.random.normal(kw, (fan_in, fan_out), dtype)
            b = std * jax.random.normal(kb, (fan_out,), dtype)
        layers.append(Dense(w, b))
    return tuple(layers)


def apply(
    params: Params,
    x: jax.Array,
    activation: str = "tanh",
    final: str | None = None,
    precision: str = "default",
) -> jax.Array:
    """The network on ``x`` (``[in]`` or ``[..., in]``); ``activation`` between layers, ``final`` last."""
    act, prec = ACTIVATIONS[activation], dot_precision(precision)
    for layer in params[:-1]:
        x = act(jnp.matmul(x, layer.w, precision=prec) + layer.b)
    x = jnp.matmul(x, params[-1].w, precision=prec) + params[-1].b
    return x if final is None else ACTIVATIONS[final](x)


def num_params(params: Params) -> int:
    return sum(int(leaf.size) for leaf in jax.tree.leaves(params))
