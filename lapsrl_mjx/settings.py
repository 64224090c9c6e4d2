"""Settings: frozen dataclasses composed of parts, their one validator, and building them from sweep tables.

A config's fields are leaves (numbers, words, flags) or parts (frozen dataclasses of their own: ``prior``,
``schedule``, ``sampler``, ``model``, ``planner``), each declared next to the code that uses it. A leaf's
``metadata``: ``range`` ``(lo, hi)`` (``None``: unbounded); ``choices``; ``words`` a number field also
takes (``"alpha/n"``); ``traced``, a number that enters the episode only through traced arithmetic, so
variants differing only in such numbers run as one program (``grouping.groups``; a traced word enters as
NaN, :func:`traced_value`); ``legacy``, the flat name older sweep files and results used (``prior_mean``).

:func:`check` is the one validator (every config and part calls it in ``__post_init__``). :func:`build`
makes a config from sweep tables: parts as sub-tables, dotted names (``schedule.alpha_per_n``) or flat ones.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import typing
from typing import Any

STRICT = {"range": (1e-12, None)}  # a positive number
TRACED = {**STRICT, "traced": True}  # a positive number that may be traced
POSITIVE = {"range": (1, None)}  # a positive integer
NONNEG = {"range": (0.0, None)}  # a number >= 0
UNIT = {"range": (0.0, 1.0)}  # a number in [0, 1]
# settings the package no longer has: what an old sweep file that sets one should do instead
REMOVED = {
    "sampler_loop": "the sampler has one loop layout (the nested one); delete the line",
    "fused_difference": "no longer the sampler's (a benchmark's; the same chain either way); delete the line",
    "agent": "this experiment has one agent; delete the line",
    "init": "this experiment has one initialisation (chained); delete the line",
    "grad_block": "the sampler chooses its gradient blocks from the capacity and the model; delete the line",
    "unroll": "the sampler chooses its loop's unroll for the backend; delete the line",
    "sampler_unroll": "the sampler chooses its loop's unroll for the backend; delete the line",
    "parametrisation": "the model has one (delta targets, models/dynamics.py); delete the line",
    "oracle_in_episode": "the same-state regret pairs the oracle sweep's results (reacher_oracle."
    "regret_vs_oracle); delete the line",
}


class SettingError(ValueError):
    """A bad setting; ``key`` is its dotted path, ``message`` the reason (``str``: both, one line)."""

    def __init__(self, key: str, message: str):
        super().__init__(f"{key}: {message}" if key else message)
        self.key, self.message = key, message

    def under(self, prefix: str) -> SettingError:
        return SettingError(f"{prefix}.{self.key}" if self.key else prefix, self.message)


def explicit(words: tuple[str, ...], lo: float) -> dict:
    """Metadata of a setting that is a number ``>= lo`` or one of ``words``."""
    return {"range": (lo, None), "words": words}


def traced_or_word(word: str, lo: float) -> dict:
    """Metadata of a traced number ``>= lo`` that may also be ``word`` (NaN in a group's program)."""
    return {**explicit((word,), lo), "traced": True}


def traced_value(obj: Any, path: str) -> float | None:
    """The number a traced setting enters a group's program as: a number as it is, the field's word as
    NaN; ``None`` for anything else (then the setting is structure, as an untraced one)."""
    value = get(obj, path)
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return float(value)
    return float("nan") if isinstance(value, str) else None


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _options(typ: Any) -> tuple:
    if typing.get_origin(typ) in (typing.Union, type(int | None)):
        return tuple(o for o in typing.get_args(typ) if o is not type(None))
    return (typ,)


def _settable(cls_or_obj: Any) -> tuple[dataclasses.Field, ...]:
    """The fields a config takes (``init=False`` fields are fixed by the class, not settings)."""
    return tuple(f for f in dataclasses.fields(cls_or_obj) if f.init)


def is_part(typ: Any) -> bool:
    return isinstance(typ, type) and dataclasses.is_dataclass(typ)


def parts(cls: type) -> dict[str, type]:
    """``{field: part class}`` of a config class."""
    hints = _hints(cls)
    return {f.name: hints[f.name] for f in _settable(cls) if is_part(hints[f.name])}


def check_value(key: str, value: Any, typ: Any, meta: dict) -> Any:
    """``value`` checked against the annotation ``typ`` and ``meta`` (ints widened to float where the
    annotation is float); raises :class:`SettingError`."""
    options = _options(typ)
    if not all(o in (int, float, bool, str) for o in options):
        return value
    number = isinstance(value, int | float) and not isinstance(value, bool)
    fits = {float: number, int: number and isinstance(value, int), bool: isinstance(value, bool)}
    fits[str] = isinstance(value, str)
    first = next((o for o in options if fits[o]), None)
    if first is None:
        want = " or ".join(getattr(o, "__name__", str(o)) for o in options)
        raise SettingError(key, f"expected {want}, got {type(value).__name__} {value!r}")
    ok = float(value) if first is float else value
    words = meta.get("words")
    if words is not None and isinstance(ok, str) and ok not in words:
        raise SettingError(key, f"must be a number or one of {', '.join(map(repr, words))}, got {ok!r}")
    choices = meta.get("choices")
    if choices is not None and ok not in choices:
        raise SettingError(key, f"must be one of {', '.join(map(repr, choices))}, got {ok!r}")
    lo, hi = meta.get("range", (None, None))
    if isinstance(ok, int | float) and not isinstance(ok, bool):
        if (lo is not None and ok < lo) or (hi is not None and ok > hi):
            span = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
            alt = f" or one of {', '.join(map(repr, words))}" if words else ""
            raise SettingError(key, f"must be in {span}{alt}, got {ok!r}")
    return ok


def check(obj: Any) -> None:
    """The validator of a config or part (call it in ``__post_init__``): every leaf against its
    annotation and metadata (ints widened to float in place), every part of its class, then the
    object's own ``validate()`` (``None`` or a one-line message). A traced field holding an array (the
    runner's variant groups) is not checked. Raises :class:`SettingError`."""
    cls, hints = type(obj), _hints(type(obj))
    for f in _settable(obj):
        value, typ = getattr(obj, f.name), hints[f.name]
        if is_part(typ):
            if not isinstance(value, typ):
                raise SettingError(f.name, f"expected a {typ.__name__} (a table), got {value!r}")
            continue
        if f.metadata.get("traced") and not isinstance(value, int | float | str):
            continue
        checked = check_value(f.name, value, typ, dict(f.metadata))
        if type(checked) is not type(value):  # an int where the annotation says float
            object.__setattr__(obj, f.name, checked)
    validate = getattr(cls, "validate", None)
    problem = validate(obj) if validate is not None else None
    if problem:
        raise SettingError("", problem)


def paths(cls: type) -> list[str]:
    """Every leaf of a config class as a dotted path (``schedule.alpha_per_n``)."""
    out, sub = [], parts(cls)
    for f in _settable(cls):
        out += [f"{f.name}.{p}" for p in paths(sub[f.name])] if f.name in sub else [f.name]
    return out


def _find(cls: type, key: str) -> str | None:
    """The dotted path of the part field that a flat ``key`` names (by name or legacy name), if one."""
    found = [
        f"{name}.{f.name}"
        for name, part in parts(cls).items()
        for f in _settable(part)
        if key in (f.name, f.metadata.get("legacy"))
    ]
    return found[0] if len(found) == 1 else None


def _legacy_leaf(cls: type, key: str) -> str | None:
    return next((f.name for f in _settable(cls) if f.metadata.get("legacy") == key), None)


def flatten(cls: type, table: dict, *, lenient: bool = False, hide: tuple[str, ...] = ()) -> dict[str, Any]:
    """A sweep table (sub-tables, dotted keys or flat names) as ``{dotted path: value}``; raises
    :class:`SettingError` for an unknown or removed key (``lenient``: leaves those out; ``hide``: settings
    the message's list of known keys leaves out)."""
    out: dict[str, Any] = {}
    leaves = {f.name for f in _settable(cls)}
    sub = parts(cls)
    for key, value in table.items():
        head, dot, rest = key.partition(".")
        if (dot and head in sub) or (key in sub and isinstance(value, dict)):
            name, inner = (head, {rest: value}) if dot else (key, value)
            try:
                out.update({f"{name}.{k}": v for k, v in flatten(sub[name], inner, lenient=lenient).items()})
            except SettingError as err:
                raise err.under(name) from None
        elif key in leaves and key not in sub:
            out[key] = value
        elif _legacy_leaf(cls, key):
            out[_legacy_leaf(cls, key)] = value
        elif not dot and _find(cls, key):
            out[_find(cls, key)] = value
        elif lenient:
            continue
        elif key in sub:
            raise SettingError(key, f"expected a table of {sub[key].__name__} settings, got {value!r}")
        elif key in REMOVED:
            raise SettingError(key, f"removed: {REMOVED[key]}")
        else:
            known = ", ".join(p for p in paths(cls) if p not in hide)
            raise SettingError(key, f"unknown key (known: {known})")
    return out


def build(cls: type, values: dict | None = None, /, *, lenient: bool = False, **flat: Any) -> Any:
    """A config of class ``cls`` from settings in any form :func:`flatten` takes (its parts start from
    the class's defaults). Raises :class:`SettingError` (``lenient``: unknown keys are left out, as
    for results folders written by an older version)."""
    return _assemble(cls, flatten(cls, {**(values or {}), **flat}, lenient=lenient))


def _split(dotted: dict[str, Any]) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """``{dotted path: value}`` -> (this level's leaves, ``{part: its dotted paths}``)."""
    top, by_part = {}, {}
    for key, value in dotted.items():
        head, dot, rest = key.partition(".")
        if dot:
            by_part.setdefault(head, {})[rest] = value
        else:
            top[key] = tuple(value) if isinstance(value, list) else value
    return top, by_part


def _with_parts(top: dict[str, Any], by_part: dict[str, dict], base) -> dict[str, Any]:
    """``top`` with each part rebuilt from ``base(name)`` and its paths (errors named under the part)."""
    for name, inner in by_part.items():
        try:
            top[name] = _replace(base(name), inner)
        except SettingError as err:
            raise err.under(name) from None
    return top


def _assemble(cls: type, dotted: dict[str, Any]) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    top, by_part = _split(dotted)
    try:
        return cls(**_with_parts(top, by_part, lambda name: _default(fields[name])))
    except TypeError as err:
        raise SettingError("", str(err)) from None


def _default(f: dataclasses.Field) -> Any:
    return f.default if f.default_factory is dataclasses.MISSING else f.default_factory()


def _replace(obj: Any, dotted: dict[str, Any]) -> Any:
    """``obj`` with the leaves at ``dotted`` paths replaced (parts rebuilt, each checked)."""
    top, by_part = _split(dotted)
    return dataclasses.replace(obj, **_with_parts(top, by_part, lambda name: getattr(obj, name)))


def with_unchecked(obj: Any, dotted: dict[str, Any]) -> Any:
    """A copy of ``obj`` with the leaves at the dotted paths set, not validated again (the runner puts
    traced arrays in place of numbers each validated in its own variant)."""
    new = copy.copy(obj)
    top, by_part = _split(dotted)
    for name, value in top.items():
        object.__setattr__(new, name, value)
    for name, inner in by_part.items():
        object.__setattr__(new, name, with_unchecked(getattr(obj, name), inner))
    return new


def update(obj: Any, values: dict | None = None, /, **flat: Any) -> Any:
    """A copy of the config ``obj`` with settings in any form :func:`flatten` takes replaced (checked)."""
    try:
        return _replace(obj, flatten(type(obj), {**(values or {}), **flat}))
    except SettingError:
        raise
    except (TypeError, ValueError) as err:
        raise SettingError("", str(err)) from None


def get(obj: Any, path: str) -> Any:
    for name in path.split("."):
        obj = getattr(obj, name)
    return obj


def traced_paths(obj: Any) -> tuple[str, ...]:
    """The dotted paths of the leaves whose metadata says ``traced=True``."""
    out, sub = [], parts(type(obj))
    for f in _settable(obj):
        if f.name in sub:
            out += [f"{f.name}.{p}" for p in traced_paths(getattr(obj, f.name))]
        elif f.metadata.get("traced"):
            out.append(f.name)
    return tuple(out)


def to_dict(obj: Any) -> dict:
    """The config as plain JSON data (parts as nested tables, tuples as lists)."""
    return json.loads(json.dumps(dataclasses.asdict(obj)))


def leaves(data: dict, prefix: str = "") -> dict[str, Any]:
    """A nested dict (:func:`to_dict`) as ``{dotted path: value}``."""
    out = {}
    for k, v in data.items():
        if isinstance(v, dict):
            out.update(leaves(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out
