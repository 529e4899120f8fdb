"""The compiled-function cache: its key tells hosts apart by their instruction sets, since
``-march=native`` code from one CPU may not run, or round alike, on another."""

from __future__ import annotations

import time
from pathlib import Path

import casadi as cs
import numpy as np
import pytest

from hneuro.solvers import codegen

CPUINFO = "processor\t: 0\nmodel name\t: AMD EPYC\nflags\t\t: fpu sse2 avx2 {extra}\n\n"


def _host(monkeypatch, extra: str) -> str:
    monkeypatch.setattr(Path, "read_text", lambda self, *a, **k: CPUINFO.format(extra=extra))
    return codegen._host_id()


def test_hosts_named_alike_with_other_instruction_sets_get_other_keys(monkeypatch):
    plain, wide = _host(monkeypatch, ""), _host(monkeypatch, "avx512f")
    assert "AMD EPYC" in plain and plain != wide
    assert _host(monkeypatch, "avx512f") == wide


def test_a_compiled_function_is_cached_and_equals_the_interpreted_one(tmp_path, monkeypatch):
    monkeypatch.setenv("HNEURO_CACHE_DIR", str(tmp_path))
    x = cs.SX.sym("x", 2)
    fn = cs.Function("sq", [x], [cs.vertcat(x[0] * x[1], cs.sin(x[0]))])
    compiled = codegen.compile_function(fn)
    if not codegen.codegen_enabled():  # no gcc: the function itself comes back
        assert compiled is fn
        return
    assert len(list(tmp_path.glob("sq_*.so"))) == 1
    np.testing.assert_allclose(compiled([0.3, -2.0]).full(), fn([0.3, -2.0]).full(), rtol=1e-15)
    codegen.compile_function(fn)  # the same source: the cached object, no second file
    assert len(list(tmp_path.glob("sq_*.so"))) == 1


def test_in_the_background_the_function_comes_back_and_the_object_follows(tmp_path,
                                                                          monkeypatch, capsys):
    """Mode ``background``: the uncompiled Function at once, one line on stderr, and the shared
    object written by a detached compile that the next call finds."""
    monkeypatch.setenv("HNEURO_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("HNEURO_CODEGEN", "background")
    if not codegen.codegen_enabled():
        return
    x = cs.SX.sym("x", 2)
    fn = cs.Function("bg", [x], [cs.vertcat(x[0] * x[1], cs.cos(x[1]))])
    assert codegen.compile_function(fn) is fn
    assert "in the background" in capsys.readouterr().err
    assert codegen.compile_function(fn) is fn  # still compiling: no second compile is started
    deadline = time.monotonic() + 120.0
    while not list(tmp_path.glob("bg_*.so")) and time.monotonic() < deadline:
        time.sleep(0.2)
    while list(tmp_path.glob("bg_*.lock")) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert [p.suffix for p in tmp_path.iterdir()] == [".so"]  # no source, partial or lock left
    compiled = codegen.compile_function(fn)
    assert compiled.is_a("External")
    np.testing.assert_allclose(compiled([0.3, -2.0]).full(), fn([0.3, -2.0]).full(), rtol=1e-15)


def test_an_unknown_mode_is_refused(monkeypatch):
    monkeypatch.setenv("HNEURO_CODEGEN", "sometimes")
    with pytest.raises(ValueError, match="HNEURO_CODEGEN"):
        codegen.codegen_mode()


def test_a_compiled_jacobian_has_no_blocks_for_the_parameters(tmp_path, monkeypatch):
    """``parameters``: the Jacobian by the other inputs is the exact one, the parameters' blocks
    are structurally empty (no instructions spent on derivatives nobody takes)."""
    monkeypatch.setenv("HNEURO_CACHE_DIR", str(tmp_path))
    x, p = cs.SX.sym("x", 2), cs.SX.sym("p", 3)
    fn = cs.Function("par", [x, p], [cs.vertcat(x[0] * p[0], cs.sin(x[1]) * p[1] * p[2])],
                     ["x", "p"], ["y"])
    jac = codegen._jacobian(fn, (1,))
    assert jac.name_in() == fn.jacobian().name_in() and jac.name_out() == ["jac_y_x", "jac_y_p"]
    xv, pv = [0.3, -2.0], [1.5, 2.0, -0.5]
    exact = fn.jacobian()(xv, pv, 0)
    np.testing.assert_allclose(jac(xv, pv, 0)[0].full(), exact[0].full(), rtol=1e-15)
    assert jac.sparsity_out(1).nnz() == 0 and exact[1].nnz() > 0
    with pytest.raises(ValueError, match="has 2 inputs"):
        codegen._jacobian(fn, (2,))
