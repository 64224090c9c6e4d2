"""The experiment record the runner consumes (see docs/architecture.md)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np


class Panel(NamedTuple):
    """One panel of an experiment's report figure.

    Attributes:
        title: panel title.
        ylabel: y-axis label.
        xlabel: x-axis label.
        values: ``[seeds, points]`` array; the report draws its mean and standard error.
        x: ``[points]`` x coordinates.
    """

    title: str
    ylabel: str
    xlabel: str
    values: np.ndarray
    x: np.ndarray


def same_episodes(metrics: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The per-episode view of an experiment whose runner unit is the episode: the metrics themselves."""
    return metrics


class Experiment(NamedTuple):
    """An experiment of the paper, as the runner sees it.

    The metrics contract: ``episode`` returns a flat dict of fixed-shape arrays per runner unit;
    ``per_episode`` turns the stacked ``[seeds, units, ...]`` metrics into per-episode ones, among them
    ``return [seeds, episodes]`` for every experiment with an episode return (the Reacher panel reads
    it). Where the unit is the episode (every experiment but TD3's and PPO's, whose unit is a training
    iteration) the view is the metrics themselves.

    Attributes:
        name: registry name (the sweep file's ``experiment``).
        config: the frozen dataclass of one variant's hyperparameters. It must have an ``episodes``
            field, which the runner fills from the sweep's top-level ``episodes`` (buffer capacities
            depend on it).
        init: ``init(key, config) -> carry`` for one seed.
        episode: ``episode(carry, config) -> (carry, metrics)`` for one seed and one episode.
        panels: ``panels(metrics, config) -> list[Panel]`` for the report (numpy in, numpy out).
        summary: ``summary(metrics, config) -> dict[str, float]``: one row of the summary table.
        per_episode: ``per_episode(metrics) -> metrics`` per episode (see above).
        environment: ``environment(config) -> dict``, how the episode's environment is built where a
            choice outside the config decides it (the MJX Reacher's mass-matrix layout); ``summary.json``
            records it. ``None``: nothing to record.
        independent_episodes: ``independent_episodes(carry, config, length) -> (carry, metrics)`` for an
            experiment whose episodes share nothing but their keys (the Reacher oracle): ``length``
            episodes of one seed at once, metrics ``[length, ...]``, what ``length`` calls of ``episode``
            give (to float32 rounding). The runner calls it for a chunk in place of scanning ``episode``.
            ``None``: episodes one after another.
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
