"""Sweep files (``sweeps/*.toml``): loading, overrides and validation.

A sweep file declares one experiment, its variants, seeds, episodes, chunk size and every
hyperparameter::

    experiment = "bandit"     # a registered experiment
    seeds = 50                # seeds run at once (a vmap axis)
    episodes = 100
    chunk = 25                # episodes per jit call / checkpoint
    seed = 0                  # base seed: seed i uses fold_in(key(seed), i)
    group = false             # true: variants that differ only in traced numbers run as one program

    [config]                  # shared by every variant
    pulls_per_episode = 20

    [config.schedule]         # a part of the config (settings.py) as a sub-table
    eps = 1.0

    [variants.psrl]           # one table per variant, overriding [config]
    agent = "psrl"

A part's setting may also be dotted (``"schedule.eps" = 1.0``, ``--set schedule.eps=1``) or flat (``eps``,
or its old name, ``prior_std``). A bad key, type or value raises :class:`SweepError` before anything runs.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any

from lapsrl_mjx import experiments, settings

TOP_LEVEL = {
    "name": str,
    "description": str,
    "experiment": str,
    "seeds": int,
    "episodes": int,
    "chunk": int,
    "seed": int,
    "group": bool,
    "config": dict,
    "variants": dict,
}
RANGES = {"seeds": (1, None), "episodes": (1, None), "chunk": (1, None), "seed": (0, 2**31 - 1)}
RUNNER_FILLED = ("episodes",)  # Config fields the runner sets from the top level


class SweepError(ValueError):
    """A bad sweep file or override; ``str(err)`` is a one-line message naming file and key."""

    def __init__(self, path: Path | str, key: str, message: str):
        super().__init__(f"{path}: {key}: {message}")
        self.path, self.key = str(path), key


@dataclasses.dataclass(frozen=True)
class Sweep:
    name: str
    path: str
    experiment: str
    seeds: int
    episodes: int
    chunk: int
    seed: int
    variants: dict[str, Any]  # variant name -> Config instance (those selected to run)
    description: str = ""
    declared: tuple[str, ...] = ()  # every variant of the file, in its order (also those not selected)
    seed_range: tuple[int, int] | None = None  # run only seeds A .. B-1 (`run --seed-range`, slices.py)
    group: bool = False  # variants that differ only in traced numbers run as one program (grouping.groups)


def build_config(path, config_cls: type, values: dict[str, Any], where: str) -> Any:
    """Validate ``values`` (flat, dotted or nested, ``settings.flatten``) and build the config."""
    try:
        return settings.build(config_cls, values)
    except settings.SettingError as err:
        raise SweepError(path, f"{where}.{err.key}" if err.key else where, err.message) from None
    except (TypeError, ValueError) as err:
        raise SweepError(path, where, str(err)) from None


def _flat(path, cls: type, table: Any, where: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise SweepError(path, where, "expected a table")
    try:
        return settings.flatten(cls, table, hide=RUNNER_FILLED)
    except settings.SettingError as err:
        raise SweepError(path, f"{where}.{err.key}", err.message) from None


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value (``10``, ``1e-3``, ``true``, ``"x"``), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _is_top_level(item: str) -> bool:
    key = item.split("=", 1)[0].strip()
    return key in TOP_LEVEL and key not in ("config", "variants")


def _override_fields(path, cls, base: dict, tables: dict, overrides: list[str]) -> None:
    """Apply ``key=value`` overrides, in order, to the flattened ``[config]`` (``base``) and variant tables:
    a setting for every variant (winning over the variant tables) or ``[variants.]VARIANT.setting``."""
    for item in overrides:
        key, text = item.split("=", 1)
        key, value = key.strip(), parse_value(text.strip())
        head, dot, rest = key.removeprefix("variants.").partition(".")
        if dot and head in tables:
            tables[head].update(_flat(path, cls, {rest: value}, f"variants.{head}"))
        elif key.startswith("variants."):
            raise SweepError(path, key, f"no variant {head!r} (have: {', '.join(tables)})")
        else:
            dotted = _flat(path, cls, {key: value}, "config")
            base.update(dotted)
            for table in tables.values():
                for k in dotted:
                    table.pop(k, None)


def load(path: str | Path, overrides: list[str] = (), only: list[str] | None = None) -> Sweep:
    """Load, override and validate a sweep file. Raises :class:`SweepError`."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(path, "file", "no such file") from None
    except IsADirectoryError:
        raise SweepError(path, "file", "a directory, not a sweep file (give a .toml file)") from None
    except OSError as err:
        raise SweepError(path, "file", err.strerror or type(err).__name__) from None
    except UnicodeDecodeError as err:
        raise SweepError(path, "file", f"not UTF-8 text (byte {err.start})") from None
    except tomllib.TOMLDecodeError as err:
        raise SweepError(path, "toml", str(err)) from None
    file_chunk_too_long = (
        isinstance(raw.get("chunk"), int)
        and isinstance(raw.get("episodes", 10), int)
        and raw["chunk"] > raw.get("episodes", 10)
    )
    overrides = list(overrides)
    for item in overrides:
        if "=" not in item:
            raise SweepError(path, item, "an override must look like key=value")
    for item in filter(_is_top_level, overrides):
        key, text = item.split("=", 1)
        raw[key.strip()] = parse_value(text.strip())
    for table in ("config", "variants"):
        if not isinstance(raw.get(table, {}), dict):
            raise SweepError(path, table, f"expected a table, got {raw[table]!r}")
    for key, value in raw.items():
        if key not in TOP_LEVEL:
            raise SweepError(path, key, f"unknown top-level key (known: {', '.join(TOP_LEVEL)})")
        want = TOP_LEVEL[key]
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            raise SweepError(path, key, f"expected {want.__name__}, got {value!r}")
        if key in RANGES:
            try:
                settings.check_value(key, value, int, {"range": RANGES[key]})
            except settings.SettingError as err:
                raise SweepError(path, key, err.message) from None
    if "experiment" not in raw:
        raise SweepError(path, "experiment", f"missing (one of: {', '.join(experiments.names())})")
    try:
        exp = experiments.get(raw["experiment"])
    except KeyError as err:
        raise SweepError(path, "experiment", err.args[0]) from None
    if "variants" in raw and not raw["variants"]:
        raise SweepError(path, "variants", "empty table: no variant to run (omit it to run [config] alone)")
    variants_raw = raw.get("variants") or {"default": {}}
    declared = tuple(variants_raw)
    cls = exp.config
    for table in [raw.get("config", {}), *(t for t in variants_raw.values() if isinstance(t, dict))]:
        for key in RUNNER_FILLED:
            if key in table:
                raise SweepError(path, key, "set at the top level of the sweep file, not per variant")
    base = _flat(path, cls, raw.get("config", {}), "config")
    tables = {name: _flat(path, cls, t, f"variants.{name}") for name, t in variants_raw.items()}
    _override_fields(path, cls, base, tables, [o for o in overrides if not _is_top_level(o)])
    if only:
        missing = [v for v in only if v not in tables]
        if missing:
            raise SweepError(path, "variants", f"no variant {missing[0]!r} (have: {', '.join(tables)})")
        tables = {k: tables[k] for k in only}
    episodes = raw.get("episodes", 10)
    # a chunk longer than the episodes is an error where it was written (the file, or --set chunk=);
    # a smaller --set episodes= for a quick look shortens the file's chunk to the episodes
    chunk_set = any(o.split("=", 1)[0].strip() == "chunk" for o in overrides)
    if "chunk" in raw and raw["chunk"] > episodes and (chunk_set or file_chunk_too_long):
        raise SweepError(path, "chunk", f"{raw['chunk']} exceeds episodes ({episodes})")
    variants = {
        name: build_config(path, cls, {**base, **table, "episodes": episodes}, f"variants.{name}")
        for name, table in tables.items()
    }
    return Sweep(
        name=raw.get("name", path.stem),
        path=str(path),
        experiment=raw["experiment"],
        seeds=raw.get("seeds", 1),
        episodes=episodes,
        chunk=min(raw.get("chunk", episodes), episodes),
        seed=raw.get("seed", 0),
        variants=variants,
        description=raw.get("description", ""),
        declared=declared,
        group=raw.get("group", False),
    )
