"""Compiled functions, their on-disk cache and the fallbacks (laksa_ocp.native)."""

from __future__ import annotations

import ctypes
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from laksa_ocp import native
from laksa_ocp.ocp import native as ocp_native

needs_cc = pytest.mark.skipif(native.c_compiler() is None, reason="no C compiler on this machine")


def _kernel(name: str = "test_kernel") -> ca.Function:
    x = ca.SX.sym("x", 4)
    a = ca.SX.sym("a")
    f = ca.sin(x[0] * x[1]) + a * ca.exp(x[2]) * x[3] ** 3
    return ca.Function(name, [x, a], [ca.hessian(f, x)[0]], {"cse": True})


def _point(name: str = "test_point") -> ca.Function:
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    out = ca.vertcat(p[0] * ca.sin(t * x[0]), x[1] * x[2] + p[1], ca.exp(-t) * x[0])
    return ca.Function(name, [t, x, p], [out])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LAKSA_OCP_CACHE", str(tmp_path))
    monkeypatch.setenv("LAKSA_OCP_COMPILE", "1")
    return tmp_path


@needs_cc
def test_compiled_kernel_matches_the_interpreted_one_and_is_cached(cache, capsys):
    fn = _kernel()
    compiled = native.compile_function(fn)
    assert compiled is not fn
    assert "compiled test_kernel" in capsys.readouterr().err  # the first build says so
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, a = rng.standard_normal(4), float(rng.standard_normal())
        # same expression graph evaluated in C and in the virtual machine: equal to
        # rounding (the C compiler may contract a*b+c into one fused operation)
        np.testing.assert_allclose(np.asarray(compiled(x, a)), np.asarray(fn(x, a)), rtol=1e-13, atol=1e-13)
    assert compiled.sparsity_out(0) == fn.sparsity_out(0)
    objects = sorted(Path(cache).glob("test_kernel_*.so"))
    assert len(objects) == 1
    stamp = objects[0].stat().st_mtime_ns
    native.compile_function(_kernel())  # the same source: loaded from the cache
    assert objects[0].stat().st_mtime_ns == stamp
    assert len(list(Path(cache).glob("test_kernel_*.so"))) == 1
    assert "compiled" not in capsys.readouterr().err  # nothing built the second time


@needs_cc
def test_the_cache_key_holds_the_flags(cache):
    native.compile_functions([_kernel()], label="keyed", flags=("-O0",))
    native.compile_functions([_kernel()], label="keyed", flags=("-O1",))
    assert len(list(Path(cache).glob("keyed_*.so"))) == 2


def test_flags_follow_the_size_of_the_largest_function(monkeypatch):
    monkeypatch.setattr(native, "LARGE_INSTRUCTIONS", 20)
    monkeypatch.setattr(native, "HUGE_INSTRUCTIONS", 1000)
    small, big = _point(), _kernel()
    assert small.n_instructions() <= 20 < big.n_instructions() <= 1000
    assert native.flags_for([small]) == native.DEFAULT_FLAGS
    monkeypatch.setattr(native, "is_gcc", lambda cc: True)
    assert native.flags_for([small, big], "gcc") == native.LARGE_FLAGS
    # gcc-only options are not given to another compiler
    monkeypatch.setattr(native, "is_gcc", lambda cc: False)
    assert native.flags_for([big], "clang") == ("-O1",)
    # the whole group's size decides the -O0 fall-back
    monkeypatch.setattr(native, "is_gcc", lambda cc: True)
    monkeypatch.setattr(native, "HUGE_INSTRUCTIONS", 50)
    assert small.n_instructions() + big.n_instructions() > 50
    assert native.flags_for([big], "gcc") == native.LARGE_FLAGS
    assert native.flags_for([small, big], "gcc") == native.HUGE_FLAGS


@needs_cc
def test_every_flag_level_computes_the_same_function(cache, capsys):
    fn = _kernel("levels")
    levels = [native.DEFAULT_FLAGS, native.HUGE_FLAGS]
    if native.is_gcc(native.c_compiler()):
        levels.append(native.LARGE_FLAGS)
    rng = np.random.default_rng(11)
    x, a = rng.standard_normal(4), float(rng.standard_normal())
    values = [np.asarray(native.compile_function(fn, flags=lv)(x, a)) for lv in levels]
    for v in values[1:]:
        # no floating-point optimisation at any level: equal to rounding (a target with
        # fused multiply-add may contract differently at different levels)
        np.testing.assert_allclose(v, values[0], rtol=1e-13, atol=1e-13)
    # the first build prints its wall and compiler CPU time
    assert re.search(r"compiled levels .* in [0-9.]+ s \([0-9.]+ s CPU\) with ", capsys.readouterr().err)


def test_an_mx_function_counts_the_instructions_of_its_expansion():
    sx = _kernel()
    args = [ca.MX.sym(sx.name_in(i), sx.sparsity_in(i)) for i in range(sx.n_in())]
    mx = ca.Function("wrapper", args, [2 * sx(*args)])
    # the MX graph itself counts a few call instructions; its C code inlines the SX one
    assert native._instructions(mx) < sx.n_instructions()
    assert native.instruction_count(mx) >= native.instruction_count(sx) == sx.n_instructions() > 0
    # a linear solver node has no SX expansion: unknown, not 0
    A, b = ca.MX.sym("A", 2, 2), ca.MX.sym("b", 2)
    assert native.instruction_count(ca.Function("solve", [A, b], [ca.solve(A, b, "lapacklu")])) is None


def test_the_ocp_kernels_follow_the_size_rule_above_the_small_ones(monkeypatch):
    sx = _kernel()
    args = [ca.MX.sym(sx.name_in(i), sx.sparsity_in(i)) for i in range(sx.n_in())]
    mx = ca.Function("wrapper", args, [sx(*args)])
    # at most LARGE_INSTRUCTIONS: KERNEL_FLAGS, whatever flags_for would say
    assert ocp_native.kernel_flags(sx) == ocp_native.kernel_flags(mx) == ocp_native.KERNEL_FLAGS
    monkeypatch.setattr(native, "is_gcc", lambda cc: True)
    monkeypatch.setattr(native, "c_compiler", lambda: "gcc")
    monkeypatch.setattr(native, "LARGE_INSTRUCTIONS", sx.n_instructions() - 1)
    assert ocp_native.kernel_flags(sx) == ocp_native.kernel_flags(mx) == native.LARGE_FLAGS
    monkeypatch.setattr(native, "HUGE_INSTRUCTIONS", sx.n_instructions() - 1)
    assert ocp_native.kernel_flags(sx) == ocp_native.kernel_flags(mx) == native.HUGE_FLAGS
    # an MX function without an SX expansion keeps the kernel flags
    A, b = ca.MX.sym("A", 2, 2), ca.MX.sym("b", 2)
    opaque = ca.Function("solve", [A, b], [ca.solve(A, b, "lapacklu")])
    assert ocp_native.kernel_flags(opaque) == ocp_native.KERNEL_FLAGS


@needs_cc
def test_an_ocp_kernel_compiles_with_its_size_flags(cache, capsys, monkeypatch):
    fn = _kernel("sized_kernel")
    monkeypatch.setattr(native, "LARGE_INSTRUCTIONS", fn.n_instructions() - 1)
    monkeypatch.setattr(native, "HUGE_INSTRUCTIONS", fn.n_instructions() - 1)
    compiled = ocp_native.compile_function(fn)
    err = capsys.readouterr().err
    assert re.search(r"compiled sized_kernel .* with \S+ -O0;", err)  # and its compile time
    x, a = np.array([0.3, -0.2, 0.5, 1.1]), 0.7
    np.testing.assert_allclose(np.asarray(compiled(x, a)), np.asarray(fn(x, a)), rtol=1e-13, atol=1e-13)


@needs_cc
def test_the_ocp_kernels_use_the_same_cache(cache):
    assert ocp_native.compile_function(_kernel("nlp_kernel")) is not None
    assert len(list(Path(cache).glob("nlp_kernel_*.so"))) == 1


def test_without_a_compiler_a_notice_and_the_interpreter(monkeypatch, capsys):
    monkeypatch.setenv("LAKSA_OCP_COMPILE", "1")
    monkeypatch.setattr(native, "c_compiler", lambda: None)
    monkeypatch.setattr(native, "_notices", set())
    fn = _kernel()
    group = native.compile_group([fn, _point()], label="no_cc")
    assert not group.compiled and group.functions["test_kernel"] is fn and not group.batched
    native.compile_group([fn], label="no_cc_again")
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no C compiler" in err[0]  # one line, once per process


def test_compilation_can_be_switched_off(tmp_path, monkeypatch):
    monkeypatch.setenv("LAKSA_OCP_CACHE", str(tmp_path))
    monkeypatch.setenv("LAKSA_OCP_COMPILE", "0")
    assert not native.compilation_enabled()
    fn = _kernel()
    assert native.compile_function(fn) is fn
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setenv("LAKSA_OCP_COMPILE", "1")
    assert native.compilation_enabled()


@needs_cc
def test_a_group_too_large_stays_interpreted(cache, monkeypatch, capsys):
    monkeypatch.setattr(native, "MAX_INSTRUCTIONS", 10)
    fn = _kernel("big_kernel")
    assert native.compile_function(fn) is fn
    assert "too many to compile" in capsys.readouterr().err


@needs_cc
def test_batched_loop_equals_the_pointwise_function(cache):
    fn = _point()
    group = native.compile_group([fn], label="batched", batched={"test_point": [2]})
    loop = group.batched["test_point"]
    rng = np.random.default_rng(5)
    n = 37
    t, X, p = rng.standard_normal(n), rng.standard_normal((n, 3)), rng.standard_normal(2)
    out = loop(n, t, X, p)
    expected = np.array([np.asarray(fn(t[k], X[k], p)).ravel() for k in range(n)])
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=1e-14)  # same C code, round-off
    with pytest.raises(ValueError, match="input 1"):
        loop(n, t, X[:-1], p)


@needs_cc
def test_scattered_loop_writes_each_component_scaled_where_asked(cache):
    fn = _point()
    loop = native.compile_group([fn], label="batched", batched={"test_point": [2]}).batched["test_point"]
    rng = np.random.default_rng(6)
    n = 11
    t, X, p = rng.standard_normal(n), rng.standard_normal((n, 3)), rng.standard_normal(2)
    table = loop(n, t, X, p)
    # component 0 alone in a row, components 1 and 2 as an (n, 2) block after it
    base, step, scale = np.array([0, n, n + 1]), np.array([1, 2, 2]), np.array([2.0, -1.0, 0.5])
    out = np.full(3 * n, np.nan)
    loop.scatter(n, (t, X, p), out, base, step, scale)
    np.testing.assert_array_equal(out[:n], table[:, 0] * 2.0)  # the same product: exact
    np.testing.assert_array_equal(out[n:].reshape(n, 2), table[:, 1:] * np.array([-1.0, 0.5]))
    with pytest.raises(ValueError, match="outside"):
        loop.scatter(n, (t, X, p), out[:-1], base, step, scale)
    with pytest.raises(ValueError, match="layout of 2"):
        loop.scatter(n, (t, X, p), out, base[:2], step[:2], scale[:2])


def test_buffered_call_equals_a_plain_call():
    fn = _point()
    call = native.BufferedCall(fn, ["i0", "i1", "i2"], ["o0"])
    x, p = np.array([0.1, 0.2, 0.3]), np.array([2.0, -1.0])
    first = call(i0=0.5, i1=x, i2=p)["o0"]
    np.testing.assert_array_equal(first, np.asarray(fn(0.5, x, p)).ravel())
    second = call(i0=1.5, i1=x, i2=p)["o0"]
    np.testing.assert_array_equal(second, np.asarray(fn(1.5, x, p)).ravel())
    assert not np.array_equal(first, second)  # a copy, not the reused buffer


def test_buffered_call_evaluates_on_its_own_buffers():
    """Writing into an input buffer and evaluating gives the function's value in the
    output buffer, which the next evaluation overwrites."""
    fn = _point()
    call = native.BufferedCall(fn, ["i0", "i1", "i2"], ["o0"])
    x, p = np.array([0.1, 0.2, 0.3]), np.array([2.0, -1.0])
    call.set_inputs(i1=x, i2=p)
    call.input_buffer("i0")[:] = 0.5
    call.evaluate()
    out = call.output_buffer("o0")
    first = out.copy()
    np.testing.assert_array_equal(first, np.asarray(fn(0.5, x, p)).ravel())
    call.input_buffer("i0")[:] = 1.5
    call.evaluate()
    assert call.output_buffer("o0") is out
    np.testing.assert_array_equal(out, np.asarray(fn(1.5, x, p)).ravel())
    assert not np.array_equal(first, out)


def test_single_blas_thread_restores_the_thread_counts():
    libs = native._numpy_openblas()
    if not libs:
        pytest.skip("no OpenBLAS loaded in this process")
    before = [get() for _, get in libs]
    with native.single_blas_thread():
        assert all(get() == 1 for _, get in libs)
    assert [get() for _, get in libs] == before


def test_blas_threads_are_set_on_casadis_openblas():
    libs = sorted(Path(ca.__file__).parent.glob("libcasadi-tp-openblas.so*"))
    if not libs:
        pytest.skip("this CasADi build has no bundled OpenBLAS")
    assert native.limit_blas_threads(0) is False  # 0: leave the library alone
    assert native.limit_blas_threads(1) is True
    assert ctypes.CDLL(str(libs[0])).openblas_get_num_threads() == 1
