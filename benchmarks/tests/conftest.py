"""The benchmarks' tests run with the package tests' setup: ``tests/conftest.py`` (the session's XLA cache,
its XLA flag probe and the file order, which holds for both folders) and ``tests/programs.py``'s
comparisons. A full run (``python3 -m pytest``: pyproject's testpaths) loads ``tests/conftest.py`` first;
where this folder runs alone, the import below sets its environment up."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT / "tests") not in sys.path:
    sys.path.insert(0, str(ROOT / "tests"))

import conftest  # noqa: E402, F401  (tests/conftest.py: the environment, before jax starts)
