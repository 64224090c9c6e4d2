"""The compiled chunk programs this process keeps: a second run of one program (a resume, a test's
reference and resumed runs) is neither traced nor compiled again (XLA's cache saves the compile alone)."""

from __future__ import annotations

import collections
from typing import Any

import jax

KEPT = 4  # compiled chunk programs kept (the newest used first)
_kept: collections.OrderedDict = collections.OrderedDict()


def forget() -> None:
    """Drop the compiled chunk programs this process keeps (:func:`compiled`), e.g. after replacing a
    function that an experiment's episode calls: the kept programs were traced with the old one."""
    _kept.clear()


def compiled(key: tuple, jitted, *args) -> Any:
    """``jitted`` lowered for ``args`` and compiled, unless this process holds it. As ``jax.jit``'s own
    cache, the key is the program's inputs (``key``: experiment, config, chunk length; ``args``' shapes,
    dtypes and shardings), not the code its functions call."""
    key = (*key, _signature(*args))
    if key in _kept:
        _kept.move_to_end(key)
        return _kept[key]
    program = _kept[key] = jitted.lower(*args).compile()
    while len(_kept) > KEPT:
        _kept.popitem(last=False)
    return program


def _signature(*trees) -> tuple:
    leaves, treedef = jax.tree.flatten(trees)
    return treedef, tuple((tuple(x.shape), str(x.dtype), x.sharding) for x in leaves)
