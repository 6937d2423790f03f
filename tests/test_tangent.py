"""The O(n) tangent: structured form, block factorization, stability test, own kinematics.

References that do not share the code under test: central finite differences of the residual,
dense LAPACK solves and eigenvalues of the dense matrix, and Pinocchio's kinematics.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import Catheter, PointLoad, Section, StaticsSolver, StructuredTangent, Tendon
from models.kinematics import chain_kinematics, link_frames

#: Relative agreement of two exact computations of the same matrix product [-]: rounding of
#: sums over up to a few hundred terms of mixed magnitude.
RTOL = 1e-10


def catheter(friction: float = 0.1) -> Catheter:
    return Catheter(
        name="two-section",
        length=0.08,
        outer_diameter=3e-3,
        sections=(
            Section(length=0.05, bending_stiffness=4e-4, torsional_stiffness=3e-4),
            Section(length=0.03, bending_stiffness=1e-4, torsional_stiffness=8e-5),
        ),
        tendons=(
            Tendon(1.2e-3, 0.3, friction_coefficient=friction),
            Tendon(1.2e-3, 2.2, anchor=0.05, friction_coefficient=0.5 * friction),
        ),
    )


def loads(kind: str) -> list[PointLoad]:
    if kind == "dead forces":
        return [PointLoad(0.08, force=[0.05, -0.02, 0.01]), PointLoad(0.031, force=[0, 0.1, 0])]
    if kind == "couples":
        return [PointLoad(0.0237, force=[0.05, -0.1, 0.02], moment=[1e-3, 0, 2e-3])]
    return [
        PointLoad(0.0237, force=[0.05, -0.1, 0.02], moment=[1e-3, 0, 2e-3]),
        PointLoad(0.06, force=[0.0, 0.1, -0.1], moment=[0, 1e-3, 0], follower=True),
    ]


CASES = [
    (torsion, friction, kind)
    for torsion in (True, False)
    for friction, kind in ((0.0, "dead forces"), (0.1, "dead forces"), (0.0, "couples"))
    + ((0.1, "followers"),)
]


@pytest.fixture(params=CASES, ids=lambda c: f"torsion={c[0]}-mu={c[1]}-{c[2]}")
def setting(request, rng):
    torsion, friction, kind = request.param
    chain = catheter(friction).discretize(13, torsion=torsion)
    solver = StaticsSolver(chain)
    problem = solver.problem([0.7, 0.4], loads(kind), gravity=[0, -9.81, 0])
    q = rng.normal(scale=0.15, size=chain.nv)
    return solver, problem, q, kind == "dead forces" and friction == 0.0


def test_structured_tangent_matches_finite_differences(setting):
    solver, problem, q, _ = setting
    tangent = solver.evaluate(q, problem).tangent
    step = 1e-6  # [rad]: central differences, truncation ~ step^2, rounding ~ 1e-16 / step
    fd = np.empty((len(q), len(q)))
    for j in range(len(q)):
        dq = np.zeros_like(q)
        dq[j] = step
        plus = solver.evaluate(q + dq, problem, tangent=False).residual
        minus = solver.evaluate(q - dq, problem, tangent=False).residual
        fd[:, j] = (plus - minus) / (2 * step)
    dense = tangent.dense()
    # 1e-6 of the largest entry: the FD error bound above, with margin.
    np.testing.assert_allclose(dense, fd, atol=1e-6 * np.abs(fd).max())


def test_matvec_solve_and_symmetry_agree_with_dense(setting, rng):
    solver, problem, q, symmetric = setting
    tangent = solver.evaluate(q, problem).tangent
    dense = tangent.dense()
    assert tangent.symmetric == symmetric
    if symmetric:
        np.testing.assert_allclose(dense, dense.T, atol=RTOL * np.abs(dense).max())
    else:
        assert np.abs(dense - dense.T).max() > 1e-8 * np.abs(dense).max()
    x = rng.normal(size=(len(q), 3))
    np.testing.assert_allclose(tangent.matvec(x), dense @ x, rtol=RTOL, atol=0)
    for transpose in (False, True):
        reference = np.linalg.solve(dense.T if transpose else dense, x)
        bound = RTOL * np.linalg.cond(dense) * np.abs(reference).max()
        for structured in (True, False):
            factor = tangent.factor(structured=structured)
            solved = factor.solve(x, transpose=transpose)
            assert np.abs(solved - reference).max() <= bound, (structured, transpose)


def _random_structured(rng, n, d, rl, ru, shift):
    """A random block-semiseparable matrix; symmetric when rl == ru and generators mirrored."""
    blocks = rng.normal(size=(n, d, d))
    blocks = blocks + blocks.transpose(0, 2, 1) + shift * np.eye(d)
    U, V = rng.normal(size=(n, d, rl)), rng.normal(size=(n, d, rl))
    return StructuredTangent(blocks, U, V, V.copy(), U.copy(), symmetric=True)


@pytest.mark.parametrize("shift", [-2.0, 0.5, 3.0, 30.0])
def test_positive_definite_test_agrees_with_eigenvalues(rng, shift):
    # Symmetric matrices near and far from definiteness: the O(n) pivot test (Sylvester) and
    # dense Cholesky must both agree with the sign of the smallest eigenvalue.
    for _ in range(5):
        tangent = _random_structured(rng, 9, 3, 2, 2, shift)
        smallest = np.linalg.eigvalsh(tangent.dense())[0]
        if abs(smallest) < 1e-6:
            continue  # too close to call in floating point
        for structured in (True, False):
            _, stable = tangent.factor_checked(structured=structured)
            assert stable == (smallest > 0), (structured, smallest)


def test_symmetric_part_has_the_symmetric_part(setting):
    solver, problem, q, _ = setting
    tangent = solver.evaluate(q, problem).tangent
    dense = tangent.dense()
    np.testing.assert_allclose(
        tangent.symmetric_part().dense(), 0.5 * (dense + dense.T), atol=RTOL * np.abs(dense).max()
    )


@pytest.mark.parametrize("torsion", [True, False])
def test_own_kinematics_match_pinocchio(torsion, rng):
    import pinocchio as pin

    chain = catheter().discretize(23, torsion=torsion)
    data = chain.model.createData()
    q = rng.normal(scale=0.3, size=chain.nv)
    pin.computeJointJacobians(chain.model, data, q)
    J, frames = chain_kinematics(chain, q)
    reference = link_frames(chain, data)
    # Pinocchio reads the joint offsets from the URDF's 12-digit text: 1e-12 of the length.
    np.testing.assert_allclose(J, data.J, atol=1e-12 * chain.catheter.length)
    np.testing.assert_allclose(frames.origins, reference.origins, atol=1e-12 * 0.08)
    np.testing.assert_allclose(frames.rotations, reference.rotations, atol=1e-13)
