"""iCEM: the improved cross-entropy method for MPC (Pinneri et al. 2020), entirely on device.

The paper's Reacher experiment (appendix "Experimental details") plans with iCEM: 8 iterations,
48 trajectories, 5 elites, deterministic rollouts. This module follows the authors' reference
controller (martius-lab/iCEM, ``MpcICem.get_action``) step by step:

* action sequences ``[H, A]`` are drawn as ``clip(mean + std * noise, low, high)`` with colored noise
  along time (power spectrum ``~ f ** -beta``, independently per action dimension);
* the population decays between iterations, ``n_0 = N``, ``n_i = max(2 E, int(n_{i-1} / gamma))``;
* from the second iteration on, the best ``int(E * keep_fraction)`` elites of the previous iteration
  join the population; in the first iteration as many elites of the PREVIOUS time step join, shifted
  by one step, their last action drawn from the current distribution;
* in the last iteration the mean itself replaces the first sample;
* mean and std are refitted to the ``E`` elites with momentum ``alpha`` on BOTH (the reference code,
  ``update_distributions``: ``x = (1 - alpha) * x_elites + alpha * x``);
* the first action of the best sequence evaluated is executed; between time steps the mean is
  shifted by one step (the last entry repeated) and the std reset to ``init_std * (high - low) / 2``.

Static population sizes. The iterations run under one ``lax.scan`` with a FIXED candidate array of
``population + reused`` rows: rows past ``n_i`` are rolled out but masked to ``-inf`` before the elite
selection. That evaluates ``iterations * (N + K)`` sequences instead of ``sum(n_i) + iterations * K``,
but compiles the rollout (e.g. the MJX step scanned over the horizon) once instead of once per size.

The planner is written for one seed; the caller vmaps. ``config`` is static (close over it or pass it
as a static argument); ``dynamics`` and ``reward`` are any jittable functions of a pytree state.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lapsrl_mjx import settings
from lapsrl_mjx.planners.colored_noise import powerlaw_psd_gaussian

Dynamics = Callable[[Any, jax.Array], Any]
Reward = Callable[[Any, jax.Array, Any], jax.Array]


@dataclasses.dataclass(frozen=True)
class ICEMConfig:
    """Static iCEM settings (hashable; closed over or passed as a static argument).

    Attributes:
        action_dim: ``A``.
        horizon: planning horizon ``H`` (``>= 2``, colored noise needs two time steps).
        iterations: CEM iterations per time step (paper: 8).
        population: ``N``, sequences drawn in the first iteration (paper: 48).
        elites: ``E`` (paper: 5); capped at ``population // 2`` as in the reference.
        gamma: population decay factor between iterations (reference: 1.25).
        beta: colored-noise exponent along time (0 white, 2 brown; reference default 3).
        keep_fraction: fraction of elites reused, both between iterations and, shifted, between time
            steps (reference ``fraction_elites_reused``: 0.3).
        alpha: momentum of the mean and std update (reference: 0.1).
        init_std: initial std relative to the half-range of the action bounds (reference: 0.5).
        action_low: lower action bound, a float or one per action dimension.
        action_high: upper action bound, a float or one per action dimension.
        use_mean_actions: inject the mean as a candidate in the last iteration.
        keep_elites: reuse the previous iteration's best elites.
        shift_elites: reuse the previous time step's elites, shifted, in the first iteration.
    """

    action_dim: int
    horizon: int = 30
    iterations: int = 8
    population: int = 48
    elites: int = 5
    gamma: float = 1.25
    beta: float = 2.0
    keep_fraction: float = 0.3
    alpha: float = 0.1
    init_std: float = 0.5
    action_low: float | tuple[float, ...] = -1.0
    action_high: float | tuple[float, ...] = 1.0
    use_mean_actions: bool = True
    keep_elites: bool = True
    shift_elites: bool = True

    def __post_init__(self):
        if self.action_dim < 1 or self.horizon < 2 or self.iterations < 1:
            raise ValueError("need action_dim >= 1, horizon >= 2 and iterations >= 1")
        if self.population < 4 or self.elites < 2:
            raise ValueError("need population >= 4 and elites >= 2")
        if self.gamma < 1.0 or not 0.0 <= self.keep_fraction <= 1.0 or not 0.0 <= self.alpha < 1.0:
            raise ValueError("need gamma >= 1, keep_fraction in [0, 1] and alpha in [0, 1)")
        if np.any(self.low > self.high):
            raise ValueError("action_low must not exceed action_high")

    @property
    def low(self) -> np.ndarray:
        """Lower bounds, shape ``[A]``."""
        return np.broadcast_to(np.asarray(self.action_low, np.float32), (self.action_dim,))

    @property
    def high(self) -> np.ndarray:
        """Upper bounds, shape ``[A]``."""
        return np.broadcast_to(np.asarray(self.action_high, np.float32), (self.action_dim,))

    @property
    def num_elites(self) -> int:
        """Elites actually used: ``min(elites, population // 2)`` (reference check)."""
        return min(self.elites, self.population // 2)

    @property
    def num_reused(self) -> int:
        """``K = int(E * keep_fraction)``: elites carried into the next iteration / time step."""
        return int(self.num_elites * self.keep_fraction)

    @property
    def population_sizes(self) -> tuple[int, ...]:
        """Sampled sequences per iteration, ``n_0 = N``, ``n_i = max(2E, int(n_{i-1} / gamma))``."""
        sizes = [self.population]
        for _ in range(1, self.iterations):
            sizes.append(max(2 * self.num_elites, int(sizes[-1] / self.gamma)))
        return tuple(sizes)

    @property
    def evaluations_per_step(self) -> int:
        """Dynamics calls per planning step that the padded implementation actually makes."""
        return self.iterations * (self.population + self.num_reused) * self.horizon


@dataclasses.dataclass(frozen=True)
class ICEMSettings:
    """iCEM's settings as a config part (``[planner]`` in sweep files), without the action space, which
    the environment gives (:meth:`config`).

    The paper fixes iterations (8), population (48) and elites (5); horizon 20, beta 2 and init_std
    0.1 (the reference iCEM's 0.5 makes the executed first actions noisy: the Reacher's gear 200 needs
    only small controls) are ours, chosen on CPU runs recorded in docs/experiments.md.
    """

    horizon: int = field(default=20, metadata={"range": (2, 200)})
    iterations: int = field(default=8, metadata={"range": (1, 100)})
    population: int = field(default=48, metadata={"range": (4, 10_000)})
    elites: int = field(default=5, metadata={"range": (2, 1000)})
    gamma: float = field(default=1.25, metadata={"range": (1.0, None)})
    beta: float = field(default=2.0, metadata={"range": (0.0, None)})
    keep_fraction: float = field(default=0.3, metadata={"range": (0.0, 1.0)})
    alpha: float = field(default=0.1, metadata={"range": (0.0, 0.999)})  # iCEM momentum (not the LSI alpha)
    init_std: float = field(default=0.1, metadata={"range": (1e-6, None)})

    def __post_init__(self):
        settings.check(self)

    def validate(self) -> str | None:
        if self.elites > self.population:
            return f"elites ({self.elites}) must not exceed population ({self.population})"
        return None

    def config(self, action_low: Sequence[float], action_high: Sequence[float]) -> ICEMConfig:
        """The planner's static config for the box ``[action_low, action_high]`` (one bound per action
        dimension: its length is the action dimension)."""
        low, high = tuple(float(x) for x in action_low), tuple(float(x) for x in action_high)
        if len(low) != len(high) or not low:
            raise ValueError(f"action bounds of different or zero lengths: {low}, {high}")
        return ICEMConfig(len(low), action_low=low, action_high=high, **dataclasses.asdict(self))


class ICEMState(NamedTuple):
    """iCEM's carry between time steps (one seed).

    Attributes:
        mean: ``[H, A]`` sampling mean (shifted between time steps).
        std: ``[H, A]`` sampling std (reset between time steps).
        elites: ``[E, H, A]`` the last iteration's elites, best first.
        has_elites: scalar bool, ``elites`` holds a previous time step's elites.
    """

    mean: jax.Array
    std: jax.Array
    elites: jax.Array
    has_elites: jax.Array


def _initial_std(config: ICEMConfig) -> jax.Array:
    half_range = (config.high - config.low) / 2.0
    return jnp.broadcast_to(jnp.asarray(config.init_std * half_range), (config.horizon, config.action_dim))


def init(config: ICEMConfig) -> ICEMState:
    """Fresh planner state for the start of an episode: mean at the centre of the bounds."""
    shape = (config.horizon, config.action_dim)
    centre = jnp.asarray((config.high + config.low) / 2.0)
    return ICEMState(
        mean=jnp.broadcast_to(centre, shape),
        std=_initial_std(config),
        elites=jnp.zeros((config.num_elites,) + shape),
        has_elites=jnp.asarray(False),
    )


def sample_sequences(
    key: jax.Array, mean: jax.Array, std: jax.Array, n: int, config: ICEMConfig
) -> jax.Array:
    """``n`` clipped action sequences ``[n, H, A]`` with colored noise along time."""
    noise = powerlaw_psd_gaussian(key, config.beta, (n, config.action_dim, config.horizon))
    noise = jnp.swapaxes(noise, 1, 2)  # time was the last axis for the FFT
    return jnp.clip(mean + std * noise, config.low, config.high)


def rollout_return(env_state: Any, actions: jax.Array, dynamics: Dynamics, reward: Reward) -> jax.Array:
    """Undiscounted return of one action sequence ``[H, A]`` from ``env_state`` (deterministic)."""

    def step(state, action):
        next_state = dynamics(state, action)
        return next_state, reward(state, action, next_state)

    _, rewards = jax.lax.scan(step, env_state, actions)
    return jnp.sum(rewards)


def plan(
    key: jax.Array,
    state: ICEMState,
    env_state: Any,
    dynamics: Dynamics,
    reward: Reward,
    config: ICEMConfig,
) -> tuple[jax.Array, ICEMState, dict[str, jax.Array]]:
    """One MPC step of iCEM: optimise ``[H, A]`` from ``env_state``, return the first action.

    Args:
        key: PRNG key (consumed).
        state: planner state from :func:`init` or the previous call.
        env_state: pytree state the rollouts start from.
        dynamics: ``dynamics(s, a) -> s_next``, jittable.
        reward: ``reward(s, a, s_next) -> r`` (scalar), jittable.
        config: static settings.

    Returns:
        ``(action [A], next planner state, info)`` with ``info["planned_return"]`` (return of the best
        sequence found), ``info["plan"]`` (that sequence, ``[H, A]``) and
        ``info["iteration_best_return"]`` (``[iterations]``, the best return among each iteration's
        candidates; non-decreasing when elites are kept, since deterministic rollouts re-evaluate
        the kept best sequence to the same return).
    """
    n_total, k_reused, n_elites = config.population, config.num_reused, config.num_elites
    sizes = jnp.asarray(config.population_sizes)
    last = config.iterations - 1
    returns_of = jax.vmap(lambda actions: rollout_return(env_state, actions, dynamics, reward))

    def iteration(carry, xs):
        mean, std, elites, best_return, best_plan = carry
        i, key_i = xs
        key_sample, key_tail = jax.random.split(key_i)

        # SAMPLE: n_i fresh sequences (rows past n_i are padding) plus K reused elites.
        fresh = sample_sequences(key_sample, mean, std, n_total, config)
        inject = config.use_mean_actions & (i == last)
        fresh = fresh.at[0].set(jnp.where(inject, jnp.clip(mean, config.low, config.high), fresh[0]))
        tail = sample_sequences(key_tail, mean, std, max(k_reused, 1), config)[:k_reused, -1:]
        shifted = jnp.concatenate([elites[:k_reused, 1:], tail], axis=1)
        reused = jnp.where(i == 0, shifted, elites[:k_reused])
        reused_valid = jnp.where(i == 0, state.has_elites & config.shift_elites, config.keep_elites)
        candidates = jnp.concatenate([fresh, reused], axis=0)  # [N + K, H, A]
        valid = jnp.concatenate([jnp.arange(n_total) < sizes[i], jnp.full((k_reused,), reused_valid)])

        # EVALUATE: deterministic rollouts; padding and non-finite returns never become elites.
        returns = returns_of(candidates)
        returns = jnp.where(valid & jnp.isfinite(returns), returns, -jnp.inf)

        # REFIT: elites, momentum alpha on mean and std.
        elite_returns, elite_idx = jax.lax.top_k(returns, n_elites)
        elites = candidates[elite_idx]
        mean = (1.0 - config.alpha) * elites.mean(axis=0) + config.alpha * mean
        std = (1.0 - config.alpha) * elites.std(axis=0) + config.alpha * std

        better = elite_returns[0] > best_return
        best_return = jnp.where(better, elite_returns[0], best_return)
        best_plan = jnp.where(better, elites[0], best_plan)
        return (mean, std, elites, best_return, best_plan), elite_returns[0]

    carry0 = (state.mean, state.std, state.elites, jnp.asarray(-jnp.inf), state.mean)
    xs = (jnp.arange(config.iterations), jax.random.split(key, config.iterations))
    (mean, _, elites, best_return, best_plan), trace = jax.lax.scan(iteration, carry0, xs)

    # ACT and WARM START: first action of the best sequence; shift the mean, reset the std.
    action = best_plan[0]
    next_state = ICEMState(
        mean=jnp.concatenate([mean[1:], mean[-1:]], axis=0),
        std=_initial_std(config),
        elites=elites,
        has_elites=jnp.asarray(True),
    )
    info = {"planned_return": best_return, "plan": best_plan, "iteration_best_return": trace}
    return action, next_state, info
