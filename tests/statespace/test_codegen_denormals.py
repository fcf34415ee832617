"""Compiled kernels evaluate with subnormal numbers flushed to zero, and leave the processor's mode as they found it."""

from __future__ import annotations

import platform

import casadi as ca
import numpy as np
import pytest

from sma_opt.codegen import CodegenError, compile_function, flush_denormals_in

X86 = platform.machine().lower() in ("x86_64", "amd64", "i686", "i386")


def _function() -> ca.Function:
    x = ca.SX.sym("x", 2)
    return ca.Function("denormal_probe", [x], [ca.exp(x) * 1e-300, ca.sin(x)])


@pytest.mark.skipif(not X86, reason="flush-to-zero is x86 SSE's (elsewhere the wrapper does nothing)")
def test_a_subnormal_result_is_flushed_and_everything_else_is_unchanged():
    f = _function()
    flushed, plain = compile_function(f), compile_function(f, flush_denormals=False)
    x = ca.DM([-20.0, 1.0])  # exp(-20) 1e-300 = 2.1e-309: subnormal
    a, b, reference = (np.array(g(x)[0]).ravel() for g in (flushed, plain, f))
    assert a[0] == 0.0 and 0.0 < b[0] < 2.3e-308 and b[0] == reference[0]
    assert a[1] == b[1] == reference[1]
    np.testing.assert_array_equal(np.array(flushed(x)[1]), np.array(f(x)[1]))
    # the calling thread's mode is restored: numpy's own arithmetic still makes subnormals afterwards
    assert np.float64(1e-300) * np.float64(1e-10) > 0.0


def test_the_wrapper_needs_casadis_entry_point_form():
    generator = ca.CodeGenerator("probe.c", {"with_header": False})
    generator.add(_function())
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        source = Path(generator.generate(folder + "/")).read_text()
    wrapped = flush_denormals_in(source, ["denormal_probe"])
    assert wrapped.count("SMA_OPT_FLUSH_BEGIN") == 3  # two definitions and the one call
    with pytest.raises(CodegenError, match="entry point of other is not in the form CasADi generates"):
        flush_denormals_in(source, ["other"])
    with pytest.raises(CodegenError, match="no '#include <math.h>'"):
        flush_denormals_in(source.replace("#include <math.h>", ""), ["denormal_probe"])
