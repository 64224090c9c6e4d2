"""The package's import graph (module- and function-level imports, read from the source): the modules above
the experiments (results folder, runner, sweep run, reproduction, command line) import in one direction,
with no circle, and the results folder's modules start no jax."""

import ast
import subprocess
import sys

from conftest import ROOT

PACKAGE = ROOT / "lapsrl_mjx"
# the modules above the library (samplers, models, agents, envs, experiments, ...), lowest first: each
# imports only those before it (and the library; the runner runs what the layers above hand it, so it
# knows no sweep file); the library imports only settings of them
ORDER = [
    f"lapsrl_mjx.{m}"
    for m in (
        "settings",
        "store",
        "results",
        "checkpointing",
        "runner",
        "sweeps",
        "plan",
        "slices",
        "report",
        "paper_report",
        "sweep_run",
        "record",
        "reproduce",
        "cli_parser",
        "cli",
    )
]


def _module(path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """``{module: modules of the package it imports anywhere in its source}``."""
    modules = {_module(f): f for f in PACKAGE.rglob("*.py")}

    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, f in modules.items():
        found = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                # `from lapsrl_mjx import store` imports the module lapsrl_mjx.store
                found |= {f"{node.module}.{a.name}" for a in node.names} | {node.module}
        graph[name] = {m for m in map(known, found) if m and m not in (name, "lapsrl_mjx")}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (each holds an import circle)."""
    index, low, on, stack, out = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while not comp or comp[-1] != v:
                comp.append(stack.pop())
                on.discard(comp[-1])
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def _top(module: str) -> str:
    return ".".join(module.split(".")[:2])


def test_the_orchestration_modules_import_downward_only_and_in_no_circle():
    graph = import_graph()
    rank = {m: i for i, m in enumerate(ORDER)}

    def allowed(a: str, b: str) -> bool:
        ta, tb = _top(a), _top(b)
        if tb not in rank or ta == tb or ta in ("lapsrl_mjx.tools", "lapsrl_mjx.__main__"):  # scripts: any
            return True
        return rank[tb] < rank[ta] if ta in rank else tb == "lapsrl_mjx.settings"  # the library: settings

    upward = [f"{a} -> {b}" for a in graph for b in sorted(graph[a]) if not allowed(a, b)]
    assert not upward, upward
    assert not [c for c in cycles(graph) if {_top(m) for m in c} & set(rank)], cycles(graph)


def test_the_results_folder_modules_start_no_jax():
    code = (
        "import sys\n"
        "from lapsrl_mjx import plan, record, reproduce, results, slices, store, sweeps\n"
        "import lapsrl_mjx.paper_report.data\n"
        "print(sorted(m for m in ('jax', 'orbax') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
