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

    [variants.psrl]           # one table per variant, overriding [config]
    agent = "psrl"

Validation is complete before anything is written: an unknown key, a wrong type or an
out-of-range value raises :class:`SweepError` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from pathlib import Path
from typing import Any

from lapsrl_mjx import experiments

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
# settings the package no longer has: what an old sweep file that sets one should do instead
REMOVED = {
    "sampler_loop": "the sampler has one loop layout (the nested one); delete the line",
    "fused_difference": "a benchmark option of samplers/sarah_ld.sample, not a setting; delete the line",
}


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
    group: bool = False  # variants that differ only in traced numbers run as one program (runner.groups)


def _type_name(t: Any) -> str:
    return getattr(t, "__name__", str(t))


def _check_value(path, key: str, value: Any, typ: Any, meta: dict) -> Any:
    """Check ``value`` against the annotation ``typ`` and ``meta``; return it (ints widened to float)."""
    options = typing.get_args(typ) if typing.get_origin(typ) in (typing.Union, type(int | None)) else (typ,)
    options = tuple(o for o in options if o is not type(None))
    ok = None
    for o in options:
        if o is float and isinstance(value, int | float) and not isinstance(value, bool):
            ok = float(value)
        elif o is int and isinstance(value, int) and not isinstance(value, bool):
            ok = value
        elif o is bool and isinstance(value, bool):
            ok = value
        elif o is str and isinstance(value, str):
            ok = value
        if ok is not None:
            break
    if ok is None:
        want = " or ".join(_type_name(o) for o in options)
        raise SweepError(path, key, f"expected {want}, got {type(value).__name__} {value!r}")
    words = meta.get("words")
    if words is not None and isinstance(ok, str) and ok not in words:
        raise SweepError(path, key, f"must be a number or one of {', '.join(map(repr, words))}, got {ok!r}")
    choices = meta.get("choices")
    if choices is not None and ok not in choices:
        raise SweepError(path, key, f"must be one of {', '.join(map(repr, choices))}, got {ok!r}")
    lo, hi = meta.get("range", (None, None))
    if isinstance(ok, int | float) and not isinstance(ok, bool) and not isinstance(ok, str):
        if (lo is not None and ok < lo) or (hi is not None and ok > hi):
            span = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
            alt = f" or one of {', '.join(map(repr, words))}" if words else ""
            raise SweepError(path, key, f"must be in {span}{alt}, got {ok!r}")
    return ok


def build_config(path, config_cls: type, values: dict[str, Any], where: str) -> Any:
    """Validate ``values`` against ``config_cls``'s fields and build it."""
    hints = typing.get_type_hints(config_cls)
    fields = {f.name: f for f in dataclasses.fields(config_cls)}
    out = {}
    for key, value in values.items():
        if key in REMOVED and key not in fields:
            raise SweepError(path, f"{where}.{key}", f"removed: {REMOVED[key]}")
        if key not in fields:
            known = ", ".join(sorted(f for f in fields if f not in RUNNER_FILLED))
            raise SweepError(path, f"{where}.{key}", f"unknown key (known: {known})")
        out[key] = _check_value(path, f"{where}.{key}", value, hints[key], dict(fields[key].metadata))
    try:
        cfg = config_cls(**out)
    except (TypeError, ValueError) as err:
        raise SweepError(path, where, str(err)) from None
    check = getattr(cfg, "validate", None)
    if check is not None:
        problem = check()
        if problem:
            raise SweepError(path, where, problem)
    return cfg


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value (``10``, ``1e-3``, ``true``, ``"x"``), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(raw: dict, overrides: list[str], path) -> dict:
    """Apply ``key=value`` overrides.

    Keys: a top-level key, a config field (set for every variant), or ``[variants.]VARIANT.field``.
    """
    for table in ("config", "variants"):
        if not isinstance(raw.get(table, {}), dict):
            raise SweepError(path, table, f"expected a table, got {raw[table]!r}")
    raw = {**raw, "config": dict(raw.get("config", {}))}
    raw["variants"] = {k: dict(v) if isinstance(v, dict) else v for k, v in raw.get("variants", {}).items()}
    for item in overrides:
        if "=" not in item:
            raise SweepError(path, item, "an override must look like key=value")
        key, text = item.split("=", 1)
        key, value = key.strip(), parse_value(text.strip())
        if key in TOP_LEVEL and key not in ("config", "variants"):
            raw[key] = value
        elif "." in key:
            variant, field = key.removeprefix("variants.").split(".", 1)
            if variant not in raw["variants"]:
                raise SweepError(path, key, f"no variant {variant!r} (have: {', '.join(raw['variants'])})")
            raw["variants"][variant][field] = value
        else:
            raw["config"][key] = value
            for v in raw["variants"].values():  # the command line wins over the variant tables
                if isinstance(v, dict):
                    v.pop(key, None)
    return raw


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
    raw = apply_overrides(raw, list(overrides), path)
    for key, value in raw.items():
        if key not in TOP_LEVEL:
            raise SweepError(path, key, f"unknown top-level key (known: {', '.join(TOP_LEVEL)})")
        want = TOP_LEVEL[key]
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            raise SweepError(path, key, f"expected {want.__name__}, got {value!r}")
        if key in RANGES:
            _check_value(path, key, value, int, {"range": RANGES[key]})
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
    if only:
        missing = [v for v in only if v not in variants_raw]
        if missing:
            raise SweepError(path, "variants", f"no variant {missing[0]!r} (have: {', '.join(variants_raw)})")
        variants_raw = {k: variants_raw[k] for k in only}
    episodes = raw.get("episodes", 10)
    # a chunk longer than the episodes is an error where it was written (the file, or --set chunk=);
    # a smaller --set episodes= for a quick look shortens the file's chunk to the episodes
    chunk_set = any(o.split("=", 1)[0].strip() == "chunk" for o in overrides)
    if "chunk" in raw and raw["chunk"] > episodes and (chunk_set or file_chunk_too_long):
        raise SweepError(path, "chunk", f"{raw['chunk']} exceeds episodes ({episodes})")
    variants = {}
    for name, table in variants_raw.items():
        if not isinstance(table, dict):
            raise SweepError(path, f"variants.{name}", "expected a table")
        for key in RUNNER_FILLED:
            if key in table or key in raw.get("config", {}):
                raise SweepError(path, key, "set at the top level of the sweep file, not per variant")
        values = {**raw.get("config", {}), **table, "episodes": episodes}
        variants[name] = build_config(path, exp.config, values, f"variants.{name}")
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


def folder_name(variant: str, seed_range: tuple[int, int] | None) -> str:
    """A variant's results and checkpoint folder: its name, or for seeds ``A..B-1`` of it (a slice)
    ``VARIANT.seeds_A_B``."""
    return variant if seed_range is None else f"{variant}.seeds_{seed_range[0]}_{seed_range[1]}"
