"""The gradient of an MLP's Gaussian log-likelihood, written out by hand for several parameter points.

SARAH-LD's minibatch step needs ``sum_i w_i grad log p(x_i | theta)`` at two points (``theta_k``,
``theta_{k-1}``) on the same rows. :func:`gaussian_loglik_grad` evaluates it for a stack of ``P`` points in
one forward and one backward pass (equal to ``jax.grad``'s to float32 rounding). Written out, a layer with
a thin side (at most ``thin`` inputs or outputs, :data:`THIN`) is a broadcast multiply and a reduction on a
GPU, which XLA fuses with the activation, rather than a poor fit for the matrix units; on the CPU every
layer is a matrix product (:func:`default_thin`). With ``signs`` it returns ``sum_p signs_p grad_p``
(``(1, -1)``: SARAH's minibatch difference): the sign enters the output error, and each weight gradient is
one product over the rows of every point.

Shapes: ``P`` points, ``B`` rows, widths ``sizes = (in, hidden..., out)``; the flat vector orders each
layer's ``w [fan_in, fan_out]`` then ``b [fan_out]`` (``ravel_pytree``'s order on ``mlp.Params``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp

from lapsrl_mjx.models import mlp

THIN = 16  # on a GPU, a layer with at most this many inputs or outputs is a multiply-and-reduce
# activation -> its derivative as a function of its output h = act(z)
DERIVATIVES: dict[str, Callable[[jax.Array], jax.Array]] = {
    "tanh": lambda h: 1.0 - h * h,
    "relu": lambda h: (h > 0).astype(h.dtype),
}


def _unflatten(flats: jax.Array, sizes: Sequence[int]) -> list[tuple[jax.Array, jax.Array]]:
    """``[P, d]`` -> per layer ``(w [P, fan_in, fan_out], b [P, fan_out])``."""
    layers, at = [], 0
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
        w = flats[:, at : at + fan_in * fan_out].reshape(-1, fan_in, fan_out)
        at += fan_in * fan_out
        layers.append((w, flats[:, at : at + fan_out]))
        at += fan_out
    if at != flats.shape[-1]:
        raise ValueError(f"{flats.shape[-1]} parameters for layer sizes {tuple(sizes)} ({at} expected)")
    return layers


def default_thin() -> int:
    """:data:`THIN` on a GPU, 0 (every layer a matrix product) elsewhere."""
    return THIN if jax.default_backend() == "gpu" else 0


def _forward(h: jax.Array, w: jax.Array, precision, thin: int) -> jax.Array:
    """``h [P, B, i] @ w [P, i, o] -> [P, B, o]``."""
    if min(w.shape[1:]) <= thin:
        return jnp.sum(h[..., :, None] * w[:, None], axis=-2)
    return jnp.einsum("pbi,pio->pbo", h, w, precision=precision)


def _backward(d: jax.Array, w: jax.Array, precision, thin: int) -> jax.Array:
    """``d [P, B, o] @ w[P, i, o]^T -> [P, B, i]``."""
    if min(w.shape[1:]) <= thin:
        return jnp.sum(d[..., None, :] * w[:, None], axis=-1)
    return jnp.einsum("pbo,pio->pbi", d, w, precision=precision)


def _weight_grad(h: jax.Array, d: jax.Array, precision, thin: int, over_points: bool) -> jax.Array:
    """``sum_b h [P, B, i] (x) d [P, B, o] -> [P, i, o]``; summed over the points too, ``[i, o]``."""
    if min(h.shape[-1], d.shape[-1]) <= thin:
        return jnp.sum(h[..., :, None] * d[..., None, :], axis=(0, 1) if over_points else 1)
    return jnp.einsum("pbi,pbo->io" if over_points else "pbi,pbo->pio", h, d, precision=precision)


def gaussian_loglik_grad(
    flats: jax.Array,
    x: jax.Array,
    y: jax.Array,
    weights: jax.Array,
    *,
    sizes: Sequence[int],
    std: float,
    activation: str = "tanh",
    precision: str = "highest",
    thin: int | None = None,
    signs: Sequence[float] | None = None,
) -> jax.Array:
    """``sum_b weights_b grad_theta log N(y_b; mlp_theta(x_b), std^2 I)`` at each of ``P`` points.

    Args:
        flats: ``[P, d]`` flat parameter vectors (``d = mlp num_params`` for ``sizes``).
        x: ``[B, in]`` inputs, shared by every point.
        y: ``[B, out]`` targets.
        weights: ``[B]`` row weights (zero for rows that do not count).
        sizes: the layer widths ``(in, hidden..., out)``.
        std: the likelihood's standard deviation.
        activation: ``"tanh"`` or ``"relu"`` between layers (none after the last).
        precision: of the wide layers' matrix products, a name of ``mlp.PRECISIONS``.
        thin: layers with at most this many inputs or outputs are multiply-and-reduce (0: none);
            ``None``: :func:`default_thin`.
        signs: static, ``P`` numbers: return ``sum_p signs_p grad_p`` (``(1, -1)``: the difference of
            two points' gradients); ``None``: every point's gradient.

    Returns:
        ``[P, d]``, the gradients, flattened as ``flats``; with ``signs``, ``[d]``.
    """
    if activation not in DERIVATIVES:
        raise ValueError(f"activation must be one of {tuple(DERIVATIVES)}, got {activation!r}")
    prec = mlp.dot_precision(precision)
    thin = default_thin() if thin is None else int(thin)
    act, dact = mlp.ACTIVATIONS[activation], DERIVATIVES[activation]
    layers = _unflatten(flats, sizes)
    num_points = flats.shape[0]
    if signs is not None and len(signs) != num_points:
        raise ValueError(f"{len(signs)} signs for {num_points} points")
    # FORWARD: the activations of every layer, [P, B, width]
    hs = [jnp.broadcast_to(x, (num_points, *x.shape))]
    for i, (w, b) in enumerate(layers):
        z = _forward(hs[-1], w, prec, thin) + b[:, None, :]
        hs.append(z if i == len(layers) - 1 else act(z))
    # d log N / d mean = (y - mean) / std^2, weighted per row
    d = (y[None] - hs[-1]) * (weights[None, :, None] / (std * std))
    if signs is not None:
        d = d * jnp.asarray(signs, d.dtype)[:, None, None]
    over = signs is not None
    shape = () if over else (num_points,)
    # BACKWARD: from the last layer down
    grads = []
    for i in range(len(layers) - 1, -1, -1):
        w, _ = layers[i]
        grads.append(jnp.sum(d, axis=(0, 1) if over else 1))  # b
        grads.append(_weight_grad(hs[i], d, prec, thin, over).reshape(*shape, -1))  # w
        if i:
            d = _backward(d, w, prec, thin) * dact(hs[i])
    return jnp.concatenate(grads[::-1], axis=-1)


def loglik_grad_fn(
    sizes: Sequence[int],
    std: float,
    activation: str,
    precision: str = "highest",
    thin: int | None = None,
    signs: Sequence[float] | None = None,
) -> Callable:
    """``fn(flats [P, d], rows {"x", "y"}, weights [B]) -> [P, d]``, the form ``sarah_ld`` takes as
    ``loglik_grad``; with ``signs = (1, -1)``, ``-> [d]``, its ``loglik_grad_difference``."""
    sizes = tuple(int(s) for s in sizes)
    if len(sizes) < 2 or min(sizes) < 1:
        raise ValueError(f"an MLP needs at least two positive layer sizes, got {sizes}")

    kw = {"sizes": sizes, "std": std, "activation": activation, "precision": precision, "thin": thin}

    def fn(flats, rows, weights):
        return gaussian_loglik_grad(flats, rows["x"], rows["y"], weights, signs=signs, **kw)

    return fn
