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


class Experiment(NamedTuple):
    """An experiment of the paper, as the runner sees it.

    Attributes:
        name: registry name (the sweep file's ``experiment``).
        config: the frozen dataclass of one variant's hyperparameters. It must have an ``episodes``
            field, which the runner fills from the sweep's top-level ``episodes`` (buffer capacities
            depend on it).
        init: ``init(key, config) -> carry`` for one seed.
        episode: ``episode(carry, config) -> (carry, metrics)`` for one seed and one episode.
        panels: ``panels(metrics, config) -> list[Panel]`` for the report (numpy in, numpy out).
        summary: ``summary(metrics, config) -> dict[str, float]``: one row of the summary table.
    """

    name: str
    config: type
    init: Callable[[Any, Any], Any]
    episode: Callable[[Any, Any], tuple[Any, dict]]
    panels: Callable[[dict[str, np.ndarray], Any], list[Panel]]
    summary: Callable[[dict[str, np.ndarray], Any], dict[str, float]]
