"""The experiment record the runner consumes (docs/api.md)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np


class Panel(NamedTuple):
    """One panel of an experiment's report figure."""

    title: str
    ylabel: str
    xlabel: str
    values: np.ndarray  # [seeds, points]: the report draws its mean and standard error
    x: np.ndarray  # [points]


def same_episodes(metrics: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The per-episode view of an experiment whose runner unit is the episode: the metrics themselves."""
    return metrics


class Experiment(NamedTuple):
    """An experiment of the paper, as the runner sees it.

    Attributes:
        name: registry name (the sweep file's ``experiment``).
        config: the frozen dataclass of one variant's settings, with an ``episodes`` field that the runner
            fills from the sweep's top level (buffer capacities depend on it).
        init: ``init(key, config) -> carry`` for one seed.
        episode: ``episode(carry, config) -> (carry, metrics)`` for one seed and one runner unit (an
            episode; a training iteration for TD3 and PPO): a flat dict of fixed-shape arrays.
        panels: ``panels(metrics, config) -> list[Panel]`` for the report (numpy in, numpy out).
        summary: ``summary(metrics, config) -> dict[str, float]``, one row of the summary table.
        per_episode: ``[seeds, units, ...]`` metrics to per-episode ones (with ``return [seeds, episodes]``
            where there is an episode return); the metrics themselves where the unit is the episode.
        environment: ``environment(config) -> dict``, a choice outside the config that builds the
            environment (the MJX Reacher's mass-matrix layout), recorded in ``summary.json``; or ``None``.
        independent_episodes: ``(carry, config, length) -> (carry, metrics [length, ...])``, ``length``
            episodes of one seed at once, for episodes that share nothing but their keys (the Reacher
            oracle): the runner calls it in place of scanning ``episode``. ``None``: one after another.
    """

    name: str
    config: type
    init: Callable[[Any, Any], Any]
    episode: Callable[[Any, Any], tuple[Any, dict]]
    panels: Callable[[dict[str, np.ndarray], Any], list[Panel]]
    summary: Callable[[dict[str, np.ndarray], Any], dict[str, float]]
    per_episode: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]] = same_episodes
    environment: Callable[[Any], dict] | None = None
    independent_episodes: Callable[[Any, Any, int], tuple[Any, dict]] | None = None
