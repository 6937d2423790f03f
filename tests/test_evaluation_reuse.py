"""Pure speed-ups of the statics evaluation give the numbers of the code they replace.

The equilibrium's tension Jacobian is taken from the residual's own strains and tendon
state (``StaticsSolver.evaluate(..., tension_jacobian=True)``) instead of computing them
again: it must equal :func:`models.tension_jacobian` exactly, and the derivative of the
residual by the tensions (central differences, step 10 mN: the residual is linear in the
tensions, so only rounding remains, about 1e-12 relative; tolerance 1e-9 relative).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from models import PointLoad, StaticsSolver, tension_jacobian


@pytest.fixture
def chain(frictional_chain):
    # Channel friction (the attenuation enters the Jacobian) and a helical, shorter tendon.
    return frictional_chain


@pytest.mark.parametrize("tangent", [True, False], ids=["with_tangent", "residual_only"])
def test_evaluation_tension_jacobian_is_the_function(chain, rng, tangent):
    solver = StaticsSolver(chain)
    tensions = np.array([0.7, 0.4])
    problem = solver.problem(tensions, [PointLoad(0.03, force=[0.05, -0.1, 0.02])])
    for _ in range(3):
        q = rng.normal(scale=0.1, size=chain.nv)
        evaluation = solver.evaluate(q, problem, tangent=tangent, tension_jacobian=True)
        assert evaluation.tension_jacobian is not None
        np.testing.assert_array_equal(evaluation.tension_jacobian, tension_jacobian(chain, q))
        step = 1e-2  # [N]: the residual is linear in T, a large step only cuts rounding
        columns = []
        for j in range(len(tensions)):
            dT = np.zeros_like(tensions)
            dT[j] = step
            up = solver.evaluate(q, replace(problem, tensions=tensions + dT), tangent=False)
            down = solver.evaluate(q, replace(problem, tensions=tensions - dT), tangent=False)
            columns.append((up.residual - down.residual) / (2 * step))
        numeric = np.stack(columns, axis=1)
        scale = np.abs(numeric).max()
        error = np.abs(evaluation.tension_jacobian - numeric).max() / scale
        assert error < 1e-9, f"dr/dT: relative error {error:.1e} against finite differences"
    assert solver.evaluate(q, problem).tension_jacobian is None  # not asked for
