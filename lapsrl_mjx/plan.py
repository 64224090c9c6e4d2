"""The plan of the paper's figure, ``sweeps/paper.toml``: its sweeps in order, the panel each fills, their
quick and full overrides (:func:`load_plan`); read by ``reproduce``, ``record`` and ``paper_report``."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

PAPER_PANELS = ("bandit", "cartpole", "reacher")  # Fig. 1's
PANELS = (*PAPER_PANELS, "pendulum")  # the Pendulum: beyond the paper, its own figure and section
AGENT_PANELS = ("reacher", "pendulum")  # panels of agents against an oracle: each sweep has a role
ROLES = ("oracle", "agents")
DEFAULT_PLAN = "sweeps/paper.toml"


class PlanError(ValueError):
    """A bad ``paper.toml``; ``str(err)`` is one line naming the file and the entry."""


@dataclasses.dataclass(frozen=True)
class Entry:
    """One sweep of the paper's figure."""

    name: str  # its results folder
    file: Path  # the sweep file (may not exist yet)
    panel: str  # one of PANELS (pendulum: beyond the paper)
    role: str = ""  # Reacher and Pendulum only: one of ROLES
    label: str = ""  # legend prefix (agents)
    full: tuple[str, ...] = ()  # --set items of the full reproduction only (the cost, not the run)
    quick: tuple[str, ...] = ()  # --set items of quick mode
    variants: tuple[str, ...] = ()  # run only these (default: all)

    def load(self, sets: list[str], variants: list[str] | None = None):
        """Its sweep (``sweeps.load``) with the ``--set`` items ``sets``, of ``variants`` or the entry's
        (default: all). Raises ``sweeps.SweepError``."""
        from lapsrl_mjx import sweeps

        return sweeps.load(self.file, sets, list(variants or self.variants) or None)


def default_plan_path() -> Path:
    """``sweeps/paper.toml`` in the working folder, else the one beside the package."""
    here = Path(DEFAULT_PLAN)
    return here if here.exists() else Path(__file__).resolve().parents[1] / DEFAULT_PLAN


def load_plan(path: str | Path | None = None) -> list[Entry]:
    """The sweeps of ``paper.toml`` in order. Raises :class:`PlanError`."""
    path = Path(path) if path is not None else default_plan_path()
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise PlanError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as err:
        raise PlanError(f"{path}: {err}") from None
    known = {f.name for f in dataclasses.fields(Entry)}
    entries = []
    for i, item in enumerate(raw.get("sweeps", [])):
        where = f"{path}: sweeps[{i}]"
        bad = set(item) - known
        if bad:
            raise PlanError(f"{where}: unknown key {sorted(bad)[0]!r} (known: {', '.join(sorted(known))})")
        for key in ("name", "file", "panel"):
            if not isinstance(item.get(key), str):
                raise PlanError(f"{where}: {key}: expected a string")
        if item["panel"] not in PANELS:
            raise PlanError(f"{where}: panel: must be one of {', '.join(PANELS)}, got {item['panel']!r}")
        role = item.get("role", "")
        if item["panel"] in AGENT_PANELS and role not in ROLES:
            raise PlanError(f"{where}: role: a {item['panel']} sweep needs role 'oracle' or 'agents'")
        for key in ("full", "quick"):
            sets = item.get(key, [])
            if not isinstance(sets, list) or not all(isinstance(q, str) and "=" in q for q in sets):
                raise PlanError(f"{where}: {key}: expected a list of KEY=VALUE strings")
        variants = item.get("variants", [])
        if not isinstance(variants, list) or not all(isinstance(v, str) for v in variants):
            raise PlanError(f"{where}: variants: expected a list of variant names")
        entries.append(
            Entry(
                name=item["name"],
                file=(path.parent / item["file"]),
                panel=item["panel"],
                role=role,
                label=item.get("label", ""),
                full=tuple(item.get("full", [])),
                quick=tuple(item.get("quick", [])),
                variants=tuple(variants),
            )
        )
    if not entries:
        raise PlanError(f"{path}: no [[sweeps]] entries")
    return entries


def select(
    path: str | Path | None = None, *, quick: bool = False, overrides=(), only=None
) -> list[tuple[Entry, list[str]]]:
    """The plan's sweeps in order (those named in ``only``), each with its ``--set`` items: the entry's quick
    or full ones, then those of ``overrides`` for it. Raises :class:`PlanError`."""
    entries = load_plan(path)
    names = [e.name for e in entries]
    unknown = [n for n in only or () if n not in names]
    if unknown:
        raise PlanError(f"--only: no sweep {unknown[0]!r} in the plan (have: {', '.join(names)})")
    per_sweep = split_overrides(list(overrides), names)
    return [
        (e, [*(e.quick if quick else e.full), *per_sweep[e.name]])
        for e in entries
        if not only or e.name in only
    ]


def split_overrides(items: list[str], names: list[str]) -> dict[str, list[str]]:
    """``--set`` items for every sweep (``KEY=VALUE``) or one (``SWEEP:KEY=VALUE``), per sweep name."""
    out = {n: [] for n in names}
    for item in items:
        head, _, _ = item.partition("=")
        if ":" in head:
            sweep, rest = item.split(":", 1)
            if sweep not in out:
                raise PlanError(f"--set {item}: no sweep {sweep!r} (have: {', '.join(names)})")
            out[sweep].append(rest)
        else:
            for n in names:
                out[n].append(item)
    return out
