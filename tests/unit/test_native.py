"""Compiled derivative kernels and the BLAS thread setting (laksa_ocp.ocp.native)."""

from __future__ import annotations

import ctypes
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from laksa_ocp.ocp import native


def _kernel() -> ca.Function:
    x = ca.SX.sym("x", 4)
    a = ca.SX.sym("a")
    f = ca.sin(x[0] * x[1]) + a * ca.exp(x[2]) * x[3] ** 3
    return ca.Function("test_kernel", [x, a], [ca.hessian(f, x)[0]], {"cse": True})


@pytest.mark.skipif(native.c_compiler() is None, reason="no C compiler on this machine")
def test_compiled_kernel_matches_the_interpreted_one_and_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("LAKSA_OCP_CACHE", str(tmp_path))
    fn = _kernel()
    compiled = native.compile_function(fn)
    assert compiled is not fn
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, a = rng.standard_normal(4), float(rng.standard_normal())
        # same expression graph evaluated in C and in the virtual machine: equal to
        # rounding (the C compiler may contract a*b+c into one fused operation)
        np.testing.assert_allclose(np.asarray(compiled(x, a)), np.asarray(fn(x, a)), rtol=1e-13, atol=1e-13)
    assert compiled.sparsity_out(0) == fn.sparsity_out(0)
    objects = sorted(Path(tmp_path).glob("test_kernel_*.so"))
    assert len(objects) == 1
    stamp = objects[0].stat().st_mtime_ns
    native.compile_function(_kernel())  # the same source: loaded from the cache
    assert objects[0].stat().st_mtime_ns == stamp
    assert len(list(Path(tmp_path).glob("test_kernel_*.so"))) == 1


def test_without_a_compiler_the_kernel_stays_interpreted(monkeypatch):
    monkeypatch.setattr(native, "c_compiler", lambda: None)
    fn = _kernel()
    with pytest.warns(UserWarning, match="no C compiler"):
        assert native.compile_function(fn) is fn


def test_blas_threads_are_set_on_casadis_openblas():
    libs = sorted(Path(ca.__file__).parent.glob("libcasadi-tp-openblas.so*"))
    if not libs:
        pytest.skip("this CasADi build has no bundled OpenBLAS")
    assert native.limit_blas_threads(0) is False  # 0: leave the library alone
    assert native.limit_blas_threads(1) is True
    assert ctypes.CDLL(str(libs[0])).openblas_get_num_threads() == 1
