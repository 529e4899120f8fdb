"""BufferedFunction: the ordinary call's values, to the bit, without its DM conversions."""

from __future__ import annotations

import casadi as cs
import numpy as np
import pytest

from hneuro.solvers.buffered import BufferedFunction


def _function() -> cs.Function:
    """A vector, a sparse Jacobian and a dense matrix output of a vector and a matrix input."""
    x, M = cs.SX.sym("x", 3), cs.SX.sym("M", 2, 3)
    y = cs.vertcat(cs.sin(x[0]) * x[1], x[2] ** 2, cs.exp(x[0]))
    return cs.Function("f", [x, M], [y, cs.jacobian(y, x), M @ x @ x.T + 1.0])


def test_the_values_of_the_ordinary_call_dense_sparse_and_mapped():
    f = _function()
    assert not f.sparsity_out(1).is_dense()  # the Jacobian has structural zeros
    rng = np.random.default_rng(0)
    for fn, n in ((f, 1), (f.map(4), 4)):
        buffered = BufferedFunction(fn)
        for _ in range(3):
            x, M = rng.normal(size=(3, n)), rng.normal(size=(2, 3 * n))
            if n == 1:
                x = x[:, 0]
            for got, want in zip(buffered(x, M), fn(x, M), strict=True):
                assert got.shape == want.shape
                assert np.array_equal(got, np.asarray(want))


def test_outputs_are_the_callers_not_views_of_the_buffer():
    f = _function()
    buffered = BufferedFunction(f)
    M = np.ones((2, 3))
    first = buffered(np.array([0.1, 0.2, 0.3]), M)
    kept = [a.copy() for a in first]
    buffered(np.array([1.0, 2.0, 3.0]), M)  # a second call must not overwrite the first's
    for a, b in zip(first, kept, strict=True):
        assert np.array_equal(a, b)


def test_wrong_arguments_are_refused():
    buffered = BufferedFunction(_function())
    with pytest.raises(TypeError):
        buffered(np.zeros(3))
    with pytest.raises(ValueError):
        buffered(np.zeros(4), np.zeros((2, 3)))
