"""benchmarks/tools/hlo_fusions.py: a profiled kernel's name to the HLO instruction it runs, its fused ops
and their source lines, in a program compiled here and in the older text form GPU programs print."""

import inspect

import jax
import jax.numpy as jnp

from benchmarks.tools import hlo_fusions


def _meta(op: str, line: int) -> str:
    source = 'source_file="/x/lapsrl_mjx/models/mlp_grad.py"'
    return f'metadata={{op_name="jit(step)/{op}" {source} source_line={line}}}'


OLD_FORM = (
    """HloModule jit_step

%fused_inner (p0: f32[4,8]) -> f32[4,8] {
  %p0 = f32[4,8]{1,0} parameter(0)
  ROOT %tanh.3 = f32[4,8]{1,0} tanh(%p0), @TANH
}

%fused_add (param_0.1: f32[4,8], param_1.2: f32[4,8]) -> f32[4,8] {
  %param_0.1 = f32[4,8]{1,0} parameter(0)
  %param_1.2 = f32[4,8]{1,0} parameter(1)
  %inner.1 = f32[4,8]{1,0} fusion(%param_0.1), kind=kLoop, calls=%fused_inner
  %add.7 = f32[4,8]{1,0} add(%inner.1, %param_1.2), @ADD
  ROOT %multiply.2 = f32[4,8]{1,0} multiply(%add.7, %add.7), @MUL
}

ENTRY %main (a: f32[4,8], b: f32[4,8]) -> f32[4,8] {
  %a = f32[4,8]{1,0} parameter(0)
  %b = f32[4,8]{1,0} parameter(1)
  ROOT %loop_add_fusion.8 = f32[4,8]{1,0} fusion(%a, %b), kind=kLoop, calls=%fused_add
}
""".replace("@TANH", _meta("tanh", 70))
    .replace("@ADD", _meta("add", 84))
    .replace("@MUL", _meta("mul", 84))
)


def test_a_gpu_kernel_name_finds_its_fusion_and_the_nested_ops():
    module = hlo_fusions.parse(OLD_FORM)
    info = hlo_fusions.describe(module, "loop_add_fusion_8")  # the kernel's name in a GPU profile
    assert info["hlo"] == "loop_add_fusion.8" and info["opcode"] == "fusion"
    assert info["shape"] == "f32[4,8]{1,0}"
    assert info["ops"] == {"tanh": 1, "add": 1, "multiply": 1}  # the nested fusion's op, no parameters
    assert info["sources"] == ["mlp_grad.py:84", "mlp_grad.py:70"]  # the most frequent first
    assert hlo_fusions.describe(module, "loop_add_fusion.8") == info  # the HLO name itself
    assert hlo_fusions.describe(module, "void cutlass::Kernel2<...>") is None  # a library kernel
    line = hlo_fusions.summary_line(info)
    assert line.startswith("fusion f32[4,8]{1,0}: tanh, add, multiply;") and "mlp_grad.py:84" in line
    assert hlo_fusions.summary_line(None).startswith("(no HLO")


def _model(w, x):
    h = jnp.tanh(x @ w)
    return jnp.sum(h * h, axis=0) + jnp.sum(x, axis=1).mean()


def test_a_program_compiled_here_names_the_source_lines_of_its_fused_ops():
    w, x = jnp.ones((128, 128)), jnp.ones((64, 128))
    module = hlo_fusions.parse(jax.jit(_model).lower(w, x).compile().as_text())
    assert module.instructions and module.computations
    lines, first = inspect.getsourcelines(_model)
    tanh_line = f"test_hlo_fusions.py:{first + 1}"  # h = jnp.tanh(x @ w)
    found = [hlo_fusions.describe(module, hlo_fusions.kernel_name(n)) for n in module.instructions]
    with_tanh = [f for f in found if f and "tanh" in f["ops"]]
    assert with_tanh, [f for f in found if f]
    assert any(s.startswith(tanh_line) for f in with_tanh for s in f["sources"]), with_tanh
    assert hlo_fusions.describe(module, "no_such_kernel") is None
