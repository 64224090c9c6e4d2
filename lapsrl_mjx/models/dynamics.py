"""An MLP transition model with a Gaussian likelihood: the model of model-based LaPSRL.

The network maps an environment's features ``x`` of a state and action (``[in_dim]``) to a target ``y``
(``[out_dim]``), the normalised change of the modelled state. What ``x`` and ``y`` are, and how a
prediction becomes the next state, the environment says (a :class:`ModelSpec`; the Reacher's in
``envs/reacher_model.py``, the Pendulum's in ``envs/pendulum_model.py``). The likelihood of one
transition is Gaussian with one standard deviation on every entry of ``y``; the prior over weights and
biases is elementwise (``models/priors.py``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from lapsrl_mjx import settings
from lapsrl_mjx.models import mlp


@dataclasses.dataclass(frozen=True)
class ModelSettings:
    """The dynamics model (a config part, ``[model]`` in sweep files): a ``layers x hidden`` MLP.

    Attributes:
        hidden: units per hidden layer.
        layers: hidden layers.
        activation: between layers (``models/mlp.py``'s activations).
        precision: of the network's matrix products, in the sampler's gradients and the planner's
            rollouts alike: ``"default"`` (XLA's choice; float32 on the CPU), ``"highest"`` (float32
            everywhere) or ``"tf32"`` (TF32 tensor cores on a GPU, float32 on the CPU); see
            ``models/mlp.PRECISIONS``.
    """

    hidden: int = field(default=128, metadata={"range": (1, 1024)})
    layers: int = field(default=2, metadata={"range": (1, 4)})
    activation: str = field(default="tanh", metadata={"choices": tuple(mlp.ACTIVATIONS)})
    precision: str = field(default="default", metadata={"choices": tuple(mlp.PRECISIONS)})

    def __post_init__(self):
        settings.check(self)

    @property
    def sizes(self) -> tuple[int, ...]:
        """The hidden layers' widths."""
        return (self.hidden,) * self.layers


class ModelSpec(NamedTuple):
    """What an environment supplies to the agent: static, hashable, every function for one transition.

    Attributes:
        in_dim: length of :attr:`features`.
        out_dim: length of :attr:`targets`.
        observe: ``observe(env_state) -> s``, the modelled state (a pytree) of the environment's state.
        features: ``features(s, a) -> x [in_dim]``, the network's input.
        targets: ``targets(s, a, s_next) -> y [out_dim]``, the regression target of a transition.
        next_state: ``next_state(s, a, y) -> s_next``, a prediction ``y`` made into the next modelled state.
        reward: ``reward(s, a, s_next) -> r``, the environment's known reward on modelled states.
        error: ``error(s_predicted, s_true) -> e``, the model's error on one transition (the metric).
        action_low: the action box's lower bounds, one per action dimension.
        action_high: its upper bounds.
    """

    in_dim: int
    out_dim: int
    observe: Callable[[Any], Any]
    features: Callable[[Any, jax.Array], jax.Array]
    targets: Callable[[Any, jax.Array, Any], jax.Array]
    next_state: Callable[[Any, jax.Array, jax.Array], Any]
    reward: Callable[[Any, jax.Array, Any], jax.Array]
    error: Callable[[Any, Any], jax.Array]
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]

    def sizes(self, model: ModelSettings) -> tuple[int, ...]:
        """The network's layer sizes ``(in_dim, *hidden, out_dim)``."""
        return (self.in_dim, *model.sizes, self.out_dim)


def log_likelihood(
    theta: mlp.Params, row: dict, std: float | jax.Array, activation: str, precision: str = "default"
) -> jax.Array:
    """Gaussian log-likelihood of ONE transition ``row = {"x": [in_dim], "y": [out_dim]}``."""
    mean = mlp.apply(theta, row["x"], activation, precision=precision)
    z = (row["y"] - mean) / std
    k = row["y"].shape[-1]
    log_std = math.log(std) if isinstance(std, int | float) else jnp.log(std)  # traced in a variant group
    return -0.5 * jnp.sum(z * z) - k * (log_std + 0.5 * math.log(2.0 * math.pi))


def mean_nll(
    theta: mlp.Params,
    rows: dict,
    count: jax.Array,
    std: float | jax.Array,
    activation: str,
    precision: str = "default",
) -> jax.Array:
    """Mean negative log-likelihood over the first ``count`` rows (the rest are padding)."""
    ll = jax.vmap(lambda r: log_likelihood(theta, r, std, activation, precision))(rows)
    valid = jnp.arange(ll.shape[0]) < count
    return -jnp.sum(jnp.where(valid, ll, 0.0)) / jnp.maximum(count, 1)


def init_like(sizes: tuple[int, ...]) -> mlp.Params:
    """A zero network of layer sizes ``(in, *hidden, out)`` (the template for prior draws)."""
    net = mlp.init(jax.random.key(0), sizes, "normal", std=0.0)
    return jax.tree.map(jnp.zeros_like, net)


def num_params(sizes: tuple[int, ...]) -> int:
    """Weights and biases of an MLP of layer sizes ``(in, *hidden, out)``."""
    return sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:], strict=True))
