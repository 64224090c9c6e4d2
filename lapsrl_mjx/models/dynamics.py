"""The Reacher arm model of LaPSRL: an MLP transition model, its likelihood, prior and known reward.

The agent models the arm only (paper appendix, Reacher): the target is constant in an episode and the
fingertip-minus-target vector is a function of the joint angles, so the model maps the features

    x = [cos q (2), sin q (2), qvel / 10 (2), action (2)]                             shape [8]

to a normalised change of the arm state

    y = [(q' - q) / 0.1 (2), (qvel' - qvel) / 2 (2)]                                  shape [4]

(chosen against absolute targets and raw units in ``benchmarks/studies/reacher_stepsize.py --part
adam``, which builds those itself). The scales (:data:`SCALES`) are fixed constants (not fitted to
data, so a sample's meaning never changes between episodes), of the order of the spread of
random-policy transitions (220 episodes of ``benchmarks/studies/reacher_stepsize.py``: std of ``q' - q``
0.16 and 0.13 rad, of ``qvel' - qvel`` 2.3 and 2.6 rad/s, of ``qvel`` 8.0 and 6.5 rad/s).
The likelihood is Gaussian with the paper's standard deviation (0.5) on every entry of ``y``, i.e.
in these normalised units. The prior is elementwise Gaussian over every weight and bias
(``models/priors.py``).

The fingertip comes from the modelled joint angles by forward kinematics with the arm's link lengths
(0.1 m from joint0 to joint1, 0.11 m from joint1 to the fingertip; ``assets/reacher.xml``), and the
reward is Reacher-v5's, so iCEM plans in the sampled model with the true reward.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from lapsrl_mjx import settings
from lapsrl_mjx.models import mlp

LINK0 = 0.1  # joint0 -> joint1 (m)
LINK1 = 0.11  # joint1 -> fingertip (m)


class Scales(NamedTuple):
    """Fixed normalisation constants: ``vel`` (rad/s) of the qvel input, ``dq`` (rad) of ``q' - q``,
    ``dv`` (rad/s) of ``qvel' - qvel``."""

    vel: float = 10.0
    dq: float = 0.1
    dv: float = 2.0


SCALES = Scales()  # the model's
IN_DIM, OUT_DIM = 8, 4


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


class ArmState(NamedTuple):
    """The planner's state in the model (one seed).

    Attributes:
        q: ``[2]`` joint angles (rad).
        qvel: ``[2]`` joint velocities (rad/s).
        target: ``[2]`` target position (m), constant.
    """

    q: jax.Array
    qvel: jax.Array
    target: jax.Array


def fingertip(q: jax.Array) -> jax.Array:
    """Forward kinematics: fingertip ``[2]`` (x, y in m) of joint angles ``q [2]`` (rad)."""
    a0, a01 = q[..., 0], q[..., 0] + q[..., 1]
    x = LINK0 * jnp.cos(a0) + LINK1 * jnp.cos(a01)
    y = LINK0 * jnp.sin(a0) + LINK1 * jnp.sin(a01)
    return jnp.stack([x, y], axis=-1)


def features(q: jax.Array, qvel: jax.Array, action: jax.Array) -> jax.Array:
    """The network input ``[8]`` of the module docstring."""
    return jnp.concatenate([jnp.cos(q), jnp.sin(q), qvel / SCALES.vel, action], axis=-1)


def targets(q, qvel, q_next, qvel_next) -> jax.Array:
    """The regression target ``y [4]`` of one transition."""
    return jnp.concatenate([(q_next - q) / SCALES.dq, (qvel_next - qvel) / SCALES.dv], axis=-1)


def predict(theta: mlp.Params, q, qvel, action, activation: str, precision: str = "default"):
    """The model's next ``(q', qvel')`` (``[2]`` each) from ``q``, ``qvel``, ``action``."""
    y = mlp.apply(theta, features(q, qvel, action), activation, precision=precision)
    return q + SCALES.dq * y[..., :2], qvel + SCALES.dv * y[..., 2:]


def step(theta: mlp.Params, state: ArmState, action: jax.Array, activation: str, precision: str = "default"):
    """One model transition of the planner's state (the target is carried)."""
    q, qvel = predict(theta, state.q, state.qvel, action, activation, precision)
    return ArmState(q, qvel, state.target)


def reward(state: ArmState, action: jax.Array, next_state: ArmState) -> jax.Array:
    """Reacher-v5's reward from the model's state: ``-||tip(q') - target|| - sum(action**2)``."""
    del state
    dist = jnp.linalg.norm(fingertip(next_state.q) - next_state.target)
    return -dist - jnp.sum(jnp.square(action))


def log_likelihood(theta: mlp.Params, row: dict, std: float, activation: str, precision: str = "default"):
    """Gaussian log-likelihood of ONE transition ``row = {"x": [8], "y": [k]}`` (features, targets)."""
    mean = mlp.apply(theta, row["x"], activation, precision=precision)
    z = (row["y"] - mean) / std
    k = row["y"].shape[-1]
    log_std = math.log(std) if isinstance(std, int | float) else jnp.log(std)  # traced in a variant group
    return -0.5 * jnp.sum(z * z) - k * (log_std + 0.5 * math.log(2.0 * math.pi))


def mean_nll(
    theta: mlp.Params,
    rows: dict,
    count: jax.Array,
    std: float,
    activation: str,
    precision: str = "default",
):
    """Mean negative log-likelihood over the first ``count`` rows (the rest are padding)."""
    ll = jax.vmap(lambda r: log_likelihood(theta, r, std, activation, precision))(rows)
    valid = jnp.arange(ll.shape[0]) < count
    return -jnp.sum(jnp.where(valid, ll, 0.0)) / jnp.maximum(count, 1)


def rows_from_transitions(q, qvel, action, q_next, qvel_next) -> dict:
    """Buffer rows ``{"x": [.., 8], "y": [.., 4]}`` from transitions (any leading batch shape)."""
    return {"x": features(q, qvel, action), "y": targets(q, qvel, q_next, qvel_next)}


def init_like(hidden: tuple[int, ...]) -> mlp.Params:
    """A zero network of the model's shape (the template for prior draws)."""
    net = mlp.init(jax.random.key(0), (IN_DIM, *hidden, OUT_DIM), "normal", std=0.0)
    return jax.tree.map(jnp.zeros_like, net)
