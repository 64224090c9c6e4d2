"""Checks of a frozen Config dataclass against its fields' ``metadata`` (``range``, ``choices``).

The sweep loader (``lapsrl_mjx/sweeps.py``) checks the same metadata with file and key in the
message; :func:`check_fields` lets a Config refuse bad values in ``__post_init__`` as well, so that a
Config built in code is refused before anything runs.
"""

from __future__ import annotations

import dataclasses


def check_fields(cfg) -> None:
    """Raise ``ValueError`` (one line, naming the field) if a field is outside its range or choices."""
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        choices = f.metadata.get("choices")
        if choices is not None and value not in choices:
            raise ValueError(f"{f.name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
        lo, hi = f.metadata.get("range", (None, None))
        if isinstance(value, bool) or not isinstance(value, int | float):
            continue
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            span = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
            raise ValueError(f"{f.name} must be in {span}, got {value!r}")
