"""The Reacher arm model of LaPSRL: an MLP transition model, its likelihood, prior and known reward.

The agent models the arm only (paper appendix, Reacher): the target is constant in an episode and the
fingertip-minus-target vector is a function of the joint angles, so the model maps the features

    x = [cos q (2), sin q (2), qvel / 10 (2), action (2)]                             shape [8]

to a normalised change of the arm state (``parametrisation="delta"``, the default)

    y = [(q' - q) / 0.1 (2), (qvel' - qvel) / 2 (2)]                                  shape [4]

or, for the comparison in ``benchmarks/studies/reacher_stepsize.py``, to the normalised next state
(``"absolute"``: ``[cos q', sin q', qvel' / 10]``, shape [6]). The scales (:data:`SCALES`) are fixed constants
(not fitted to data, so a sample's meaning never changes between episodes), of the order of the spread
of random-policy transitions (220 episodes of ``benchmarks/studies/reacher_stepsize.py``: std of ``q' - q``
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
    """Fixed normalisation constants: ``vel`` (rad/s) of the qvel input (and absolute output),
    ``dq`` (rad) of ``q' - q``, ``dv`` (rad/s) of ``qvel' - qvel``."""

    vel: float = 10.0
    dq: float = 0.1
    dv: float = 2.0


SCALES = Scales()  # the model's
UNIT = Scales(1.0, 1.0, 1.0)  # no normalisation (the comparison in benchmarks/studies/reacher_stepsize.py)
IN_DIM = 8
PARAMETRISATIONS = ("delta", "absolute")


@dataclasses.dataclass(frozen=True)
class ModelSettings:
    """The dynamics model (a config part, ``[model]`` in sweep files): a ``layers x hidden`` MLP.

    Attributes:
        hidden: units per hidden layer.
        layers: hidden layers.
        activation: between layers (``models/mlp.py``'s activations).
        parametrisation: ``"delta"`` (the normalised change of ``(q, qvel)``) or ``"absolute"``.
        precision: of the network's matrix products, in the sampler's gradients and the planner's
            rollouts alike: ``"default"`` (XLA's choice; float32 on the CPU), ``"highest"`` (float32
            everywhere) or ``"tf32"`` (TF32 tensor cores on a GPU, float32 on the CPU); see
            ``models/mlp.PRECISIONS``.
    """

    hidden: int = field(default=128, metadata={"range": (1, 1024)})
    layers: int = field(default=2, metadata={"range": (1, 4)})
    activation: str = field(default="tanh", metadata={"choices": tuple(mlp.ACTIVATIONS)})
    parametrisation: str = field(default="delta", metadata={"choices": PARAMETRISATIONS})
    precision: str = field(default="default", metadata={"choices": tuple(mlp.PRECISIONS)})

    def __post_init__(self):
        settings.check(self)

    @property
    def sizes(self) -> tuple[int, ...]:
        """The hidden layers' widths."""
        return (self.hidden,) * self.layers


def out_dim(parametrisation: str) -> int:
    return 4 if parametrisation == "delta" else 6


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


def features(q: jax.Array, qvel: jax.Array, action: jax.Array, sc: Scales = SCALES) -> jax.Array:
    """The network input ``[8]`` of the module docstring."""
    return jnp.concatenate([jnp.cos(q), jnp.sin(q), qvel / sc.vel, action], axis=-1)


def targets(q, qvel, q_next, qvel_next, param: str, sc: Scales = SCALES) -> jax.Array:
    """The regression target ``y`` of one transition (``[4]`` for delta, ``[6]`` for absolute)."""
    if param == "delta":
        return jnp.concatenate([(q_next - q) / sc.dq, (qvel_next - qvel) / sc.dv], axis=-1)
    return jnp.concatenate([jnp.cos(q_next), jnp.sin(q_next), qvel_next / sc.vel], axis=-1)


def predict(
    theta: mlp.Params,
    q,
    qvel,
    action,
    param: str,
    activation: str,
    sc: Scales = SCALES,
    precision: str = "default",
) -> tuple[jax.Array, jax.Array]:
    """The model's next ``(q', qvel')`` (``[2]`` each) from ``q``, ``qvel``, ``action``."""
    y = mlp.apply(theta, features(q, qvel, action, sc), activation, precision=precision)
    if param == "delta":
        return q + sc.dq * y[..., :2], qvel + sc.dv * y[..., 2:]
    q_next = jnp.arctan2(y[..., 2:4], y[..., 0:2])
    return q_next, sc.vel * y[..., 4:6]


def step(
    theta: mlp.Params,
    state: ArmState,
    action: jax.Array,
    param: str,
    activation: str,
    precision: str = "default",
) -> ArmState:
    """One model transition of the planner's state (the target is carried)."""
    q, qvel = predict(theta, state.q, state.qvel, action, param, activation, precision=precision)
    return ArmState(q, qvel, state.target)


def reward(state: ArmState, action: jax.Array, next_state: ArmState) -> jax.Array:
    """Reacher-v5's reward from the model's state: ``-||tip(q') - target|| - sum(action**2)``."""
    del state
    dist = jnp.linalg.norm(fingertip(next_state.q) - next_state.target)
    return -dist - jnp.sum(jnp.square(action))


def log_likelihood(
    theta: mlp.Params, row: dict, std: float, param: str, activation: str, precision: str = "default"
) -> jax.Array:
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
    param: str,
    activation: str,
    precision: str = "default",
):
    """Mean negative log-likelihood over the first ``count`` rows (the rest are padding)."""
    ll = jax.vmap(lambda r: log_likelihood(theta, r, std, param, activation, precision))(rows)
    valid = jnp.arange(ll.shape[0]) < count
    return -jnp.sum(jnp.where(valid, ll, 0.0)) / jnp.maximum(count, 1)


def rows_from_transitions(q, qvel, action, q_next, qvel_next, param: str, sc: Scales = SCALES) -> dict:
    """Buffer rows ``{"x": [.., 8], "y": [.., k]}`` from transitions (any leading batch shape)."""
    return {"x": features(q, qvel, action, sc), "y": targets(q, qvel, q_next, qvel_next, param, sc)}


def init_like(param: str, hidden: tuple[int, ...]) -> mlp.Params:
    """A zero network of the model's shape (the template for prior draws)."""
    net = mlp.init(jax.random.key(0), (IN_DIM, *hidden, out_dim(param)), "normal", std=0.0)
    return jax.tree.map(jnp.zeros_like, net)


def rollout_error(theta, q0, qvel0, actions, q_true, param: str, activation: str, sc: Scales = SCALES):
    """Fingertip error ``[T]`` (m) of the model rolled out open loop from ``(q0, qvel0)`` under
    ``actions [T, 2]`` against the true angles ``q_true [T, 2]`` after each step."""

    def body(s, a):
        q, qv = predict(theta, s[0], s[1], a, param, activation, sc)
        return (q, qv), q

    _, q_model = jax.lax.scan(body, (q0, qvel0), actions)
    return jnp.linalg.norm(fingertip(q_model) - fingertip(q_true), axis=-1)


def num_params(param: str, hidden: tuple[int, ...]) -> int:
    sizes = (IN_DIM, *hidden, out_dim(param))
    return sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:], strict=True))
