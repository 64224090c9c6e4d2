"""What the Reacher gives model-based LaPSRL (``models/dynamics.ModelSpec``): the arm's model.

The agent models the arm only (paper appendix, Reacher): the target is constant in an episode and the
fingertip-minus-target vector is a function of the joint angles, so the model maps the features

    x = [cos q (2), sin q (2), qvel / 10 (2), action (2)]                             shape [8]

to a normalised change of the arm state

    y = [(q' - q) / 0.1 (2), (qvel' - qvel) / 2 (2)]                                  shape [4]

(chosen against absolute targets and raw units in ``benchmarks/studies/reacher_stepsize.py --part
adam``). The scales (:data:`SCALES`) are fixed constants (not fitted to data, so a sample's meaning never
changes between episodes), of the order of the spread of random-policy transitions (220 episodes of
``benchmarks/studies/reacher_stepsize.py``: std of ``q' - q`` 0.16 and 0.13 rad, of ``qvel' - qvel`` 2.3
and 2.6 rad/s, of ``qvel`` 8.0 and 6.5 rad/s).

The fingertip comes from the modelled joint angles by forward kinematics with the arm's link lengths
(0.1 m from joint0 to joint1, 0.11 m from joint1 to the fingertip; ``assets/reacher.xml``), and the
reward is Reacher-v5's, so iCEM plans in the sampled model with the true reward. The model's error is the
one-step fingertip error (m).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from lapsrl_mjx.models import mlp
from lapsrl_mjx.models.dynamics import ModelSpec

LINK0 = 0.1  # joint0 -> joint1 (m)
LINK1 = 0.11  # joint1 -> fingertip (m)
IN_DIM, OUT_DIM = 8, 4


class Scales(NamedTuple):
    """Fixed normalisation constants: ``vel`` (rad/s) of the qvel input, ``dq`` (rad) of ``q' - q``,
    ``dv`` (rad/s) of ``qvel' - qvel``."""

    vel: float = 10.0
    dq: float = 0.1
    dv: float = 2.0


SCALES = Scales()  # the model's


class ArmState(NamedTuple):
    """The modelled state (one seed).

    Attributes:
        q: ``[2]`` joint angles (rad).
        qvel: ``[2]`` joint velocities (rad/s).
        target: ``[2]`` target position (m), constant.
    """

    q: jax.Array
    qvel: jax.Array
    target: jax.Array


def arm(state) -> ArmState:
    """The modelled state of an MJX Reacher state (``envs/reacher.ReacherState``)."""
    return ArmState(state.qpos[:2], state.qvel[:2], state.qpos[2:])


def fingertip(q: jax.Array) -> jax.Array:
    """Forward kinematics: fingertip ``[2]`` (x, y in m) of joint angles ``q [2]`` (rad)."""
    a0, a01 = q[..., 0], q[..., 0] + q[..., 1]
    x = LINK0 * jnp.cos(a0) + LINK1 * jnp.cos(a01)
    y = LINK0 * jnp.sin(a0) + LINK1 * jnp.sin(a01)
    return jnp.stack([x, y], axis=-1)


def features(q: jax.Array, qvel: jax.Array, action: jax.Array, sc: Scales = SCALES) -> jax.Array:
    """The network input ``[8]`` of the module docstring."""
    return jnp.concatenate([jnp.cos(q), jnp.sin(q), qvel / sc.vel, action], axis=-1)


def targets(q, qvel, q_next, qvel_next, sc: Scales = SCALES) -> jax.Array:
    """The regression target ``y [4]`` of one transition."""
    return jnp.concatenate([(q_next - q) / sc.dq, (qvel_next - qvel) / sc.dv], axis=-1)


def from_prediction(q, qvel, y, sc: Scales = SCALES) -> tuple[jax.Array, jax.Array]:
    """The next ``(q', qvel')`` that a network output ``y`` predicts from ``(q, qvel)``."""
    return q + sc.dq * y[..., :2], qvel + sc.dv * y[..., 2:]


def reward(state: ArmState, action: jax.Array, next_state: ArmState) -> jax.Array:
    """Reacher-v5's reward from the model's state: ``-||tip(q') - target|| - sum(action**2)``."""
    del state
    dist = jnp.linalg.norm(fingertip(next_state.q) - next_state.target)
    return -dist - jnp.sum(jnp.square(action))


def tip_error(predicted: ArmState, true: ArmState) -> jax.Array:
    """One-step fingertip error (m) of a predicted arm state."""
    return jnp.linalg.norm(fingertip(predicted.q) - fingertip(true.q))


def spec(action_low: tuple[float, ...], action_high: tuple[float, ...]) -> ModelSpec:
    """The Reacher's :class:`~lapsrl_mjx.models.dynamics.ModelSpec` (the env's action box passed in)."""

    def feats(s: ArmState, a):
        return features(s.q, s.qvel, a)

    def targs(s: ArmState, a, s_next: ArmState):
        return targets(s.q, s.qvel, s_next.q, s_next.qvel)

    def next_state(s: ArmState, a, y):
        return ArmState(*from_prediction(s.q, s.qvel, y), s.target)

    return ModelSpec(
        IN_DIM,
        OUT_DIM,
        arm,
        feats,
        targs,
        next_state,
        reward,
        tip_error,
        action_low,
        action_high,
    )


def predict(theta, q, qvel, action, activation: str, precision: str = "default"):
    """The network's next ``(q', qvel')`` (``[2]`` each, any leading batch shape) of ``q, qvel, action``."""
    y = mlp.apply(theta, features(q, qvel, action), activation, precision=precision)
    return from_prediction(q, qvel, y)
