"""docs/api.md's example runs: SARAH-LD's draws agree with the exact posterior, as the page says."""

import contextlib
import io
import re
from pathlib import Path

import pytest

API = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def _example() -> str:
    """The page's first Python block (its runnable example)."""
    blocks = re.findall(r"```python\n(.*?)```", API.read_text(), flags=re.S)
    assert blocks, "docs/api.md has no ```python block"
    return blocks[0]


def _run(code: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(API), "exec"), {"__name__": "docs_api_example"})
    return out.getvalue()


def test_api_example_is_short_and_agrees_with_the_exact_posterior():
    code = _example()
    assert len(code.strip().splitlines()) <= 30
    printed = _run(code)  # the example asserts the agreement it prints
    lines = printed.strip().splitlines()
    assert [line.split()[0] for line in lines] == ["mean:", "cov:"]
    assert all("SARAH-LD" in line and "exact" in line for line in lines)


def test_api_example_checks_fail_for_a_chain_that_has_not_mixed():
    code = _example()
    assert "step_size=0.01" in code
    # a hundredth of the step: Langevin time 0.15, the chains stay near their start w = 0
    with pytest.raises(AssertionError):
        _run(code.replace("step_size=0.01", "step_size=0.0001"))
