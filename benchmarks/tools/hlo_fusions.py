"""What a profiled kernel runs: its HLO instruction in the compiled program, the ops fused into it and
the source lines they come from.

A GPU profile (``profiling.py``) names each XLA kernel after the HLO instruction it runs, with
the instruction's dots and dashes as underscores: the fusion ``%loop_add_fusion.8`` launches as
``loop_add_fusion_8``, ``%gemm_fusion_dot.5`` as ``gemm_fusion_dot_5``. :func:`parse` reads the text of a
compiled program (``jax.jit(f).lower(...).compile().as_text()``) and :func:`describe` finds the
instruction of a kernel's name and sums up what it computes: its opcode and shape, the opcodes of the
computation it calls (a fusion's fused ops, nested fusions included) and the source lines of those
ops (from their metadata: ``source_file``/``source_line``, or the program's table of stack frames in
newer XLA). Library kernels (cuBLAS, cuDNN) carry no HLO name and are not found.

    compiled = jax.jit(f).lower(*args).compile()
    module = hlo_fusions.parse(compiled.as_text())
    hlo_fusions.describe(module, "loop_add_fusion_8")
    # {"hlo": "loop_add_fusion.8", "opcode": "fusion", "shape": "f32[50,128]{1,0}",
    #  "ops": {"add": 2, "multiply": 1}, "sources": ["mlp_grad.py:84 (_backward)"]}
"""

from __future__ import annotations

import os
import re
from collections import Counter
from dataclasses import dataclass, field

_INSTRUCTION = re.compile(r"^\s*(?:ROOT\s+)?%([\w.\-]+)\s*=\s*(.+?)\s+([a-z][\w\-]*)\((.*)$")
_COMPUTATION = re.compile(r"^(?:ENTRY\s+)?%([\w.\-]+)\s*\(.*\)\s*->\s*.*\{\s*$")
_CALLS = re.compile(r"\bcalls=%([\w.\-]+)")
_SOURCE = re.compile(r'source_file="([^"]*)"\s+source_line=(\d+)')
_FRAME = re.compile(r"stack_frame_id=(\d+)")
_TABLE_ROW = re.compile(r"^(\d+)\s+(.*)$")
# opcodes that move or name data without computing: left out of a kernel's ops
_PLUMBING = frozenset({"parameter", "constant", "bitcast", "tuple", "get-tuple-element"})
_SECTIONS = ("FileNames", "FunctionNames", "FileLocations", "StackFrames")


@dataclass(frozen=True)
class Instruction:
    name: str
    shape: str
    opcode: str
    calls: tuple[str, ...]
    source: str | None  # "file.py:line (function)" of its metadata, or None


@dataclass
class Module:
    instructions: dict[str, Instruction] = field(default_factory=dict)  # by HLO name
    computations: dict[str, list[str]] = field(default_factory=dict)  # name -> its instructions' names
    by_kernel: dict[str, str] = field(default_factory=dict)  # kernel name -> HLO name


def kernel_name(hlo_name: str) -> str:
    """The name a GPU profile gives the kernel of HLO instruction ``hlo_name``."""
    return re.sub(r"[^\w]", "_", hlo_name)


def _tables(lines: list[str]) -> dict[str, dict[int, str]]:
    """The stack-frame tables of newer XLA text (``FileNames`` ... ``StackFrames``), by section."""
    tables: dict[str, dict[int, str]] = {s: {} for s in _SECTIONS}
    section = None
    for line in lines:
        text = line.strip()
        if text in _SECTIONS:
            section = text
            continue
        row = _TABLE_ROW.match(text) if section else None
        if row:
            tables[section][int(row[1])] = row[2]
        elif section and text:
            section = None
    return tables


def _field(text: str, key: str) -> int | None:
    m = re.search(rf"\b{key}=(\d+)", text)
    return int(m[1]) if m else None


def _frame_source(tables: dict[str, dict[int, str]], frame_id: int) -> str | None:
    """``file.py:line (function)`` of a stack frame's own location (the innermost of its call stack)."""
    frame = tables["StackFrames"].get(frame_id)
    location = tables["FileLocations"].get(_field(frame, "file_location_id")) if frame else None
    if location is None:
        return None
    file = tables["FileNames"].get(_field(location, "file_name_id"), "?").strip('"')
    function = tables["FunctionNames"].get(_field(location, "function_name_id"), "?").strip('"')
    return f"{os.path.basename(file)}:{_field(location, 'line')} ({function})"


def _source(rest: str, tables: dict[str, dict[int, str]]) -> str | None:
    m = _SOURCE.search(rest)
    if m:
        return f"{os.path.basename(m[1])}:{m[2]}"
    m = _FRAME.search(rest)
    return _frame_source(tables, int(m[1])) if m else None


def parse(hlo_text: str) -> Module:
    """The instructions and computations of a compiled program's HLO text."""
    lines = hlo_text.splitlines()
    tables = _tables(lines)
    module, current = Module(), None
    for line in lines:
        head = _COMPUTATION.match(line)
        if head:
            current = head[1]
            module.computations[current] = []
            continue
        if line.strip() == "}":
            current = None
            continue
        m = _INSTRUCTION.match(line)
        if not m or current is None:
            continue
        name, shape, opcode, rest = m[1], m[2], m[3], m[4]
        calls = tuple(_CALLS.findall(rest))
        module.instructions[name] = Instruction(name, shape, opcode, calls, _source(rest, tables))
        module.computations[current].append(name)
        module.by_kernel.setdefault(kernel_name(name), name)
    return module


def _body_ops(module: Module, computation: str, ops: Counter, sources: Counter, seen: set) -> None:
    if computation in seen:
        return
    seen.add(computation)
    for name in module.computations.get(computation, ()):
        ins = module.instructions[name]
        if ins.opcode in _PLUMBING:
            continue
        if ins.opcode == "fusion":  # a nested fusion: its ops, not the word
            for c in ins.calls:
                _body_ops(module, c, ops, sources, seen)
            continue
        ops[ins.opcode] += 1
        if ins.source:
            sources[ins.source] += 1


def describe(module: Module, kernel: str, max_sources: int = 3) -> dict | None:
    """What the kernel named ``kernel`` computes (``None`` if no instruction of the program has that
    name: a library call or another program's kernel). ``ops`` counts the opcodes of the computation
    the instruction calls (a fusion's body, not a reduction's adder), or is its own; ``sources`` lists the
    most frequent source lines of those ops, or the instruction's own when its body has none."""
    name = module.by_kernel.get(kernel) or (kernel if kernel in module.instructions else None)
    if name is None:
        return None
    ins = module.instructions[name]
    ops: Counter = Counter()
    sources: Counter = Counter()
    seen: set = set()
    for c in ins.calls:
        _body_ops(module, c, ops, sources, seen)
    if not ops:
        ops[ins.opcode] += 1
    if not sources and ins.source:
        sources[ins.source] += 1
    return {
        "hlo": name,
        "opcode": ins.opcode,
        "shape": ins.shape,
        "ops": dict(ops.most_common()),
        "sources": [s for s, _ in sources.most_common(max_sources)],
    }


def summary_line(info: dict | None) -> str:
    """One table cell: ``fusion f32[50,128]: add 2, multiply 1; mlp_grad.py:84 (_backward)``."""
    if info is None:
        return "(no HLO instruction of that name)"
    ops = ", ".join(f"{op} {k}" if k > 1 else op for op, k in info["ops"].items())
    where = "; " + ", ".join(info["sources"]) if info["sources"] else ""
    return f"{info['opcode']} {info['shape']}: {ops}{where}"
