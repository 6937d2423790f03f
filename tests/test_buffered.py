"""BufferedFunction: CasADi's buffer evaluation gives the numbers of a plain call."""

from __future__ import annotations

import casadi as ca
import numpy as np

from observer.buffered import BufferedFunction


def test_buffered_evaluation_equals_a_casadi_call():
    x = ca.SX.sym("x", 3)
    m = ca.SX.sym("m", 2, 2)  # a matrix input: flattened column-major
    outputs = [ca.sin(x) * m[0, 1], ca.mtimes(m, x[:2]), ca.sumsqr(x)]
    buffered = BufferedFunction([x, m], outputs, "f")
    plain = ca.Function("g", [x, m], outputs)
    rng = np.random.default_rng(0)
    results = []
    for _ in range(3):
        xv, mv = rng.normal(size=3), rng.normal(size=(2, 2))
        got = buffered(xv, mv)
        expected = [np.array(y).ravel(order="F") for y in plain(xv, mv)]
        assert [len(g) for g in got] == [3, 2, 1]
        for g, e in zip(got, expected, strict=True):
            np.testing.assert_array_equal(g, e)
        results.append((got, expected))
    # Each call's results are its own: later calls do not overwrite them.
    for got, expected in results:
        for g, e in zip(got, expected, strict=True):
            np.testing.assert_array_equal(g, e)
