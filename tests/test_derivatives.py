"""Every Jacobian and sensitivity of the statics against central finite differences.

Step 1e-6 (rad, N, m-scaled) with central differences: truncation ~1e-12 relative, rounding
~1e-10 relative; tolerances are 1e-6 relative to the largest entry.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import PointLoad, StaticsSolver, joint_strain

STEP = 1e-6
RTOL = 1e-6


def assert_close_to_fd(analytic, numeric, what):
    scale = max(np.abs(numeric).max(), 1e-300)
    error = np.abs(analytic - numeric).max() / scale
    assert error < RTOL, f"{what}: relative error {error:.2e} against finite differences"


def central(f, x, step=STEP):
    columns = []
    for i in range(len(x)):
        dx = np.zeros_like(x)
        dx[i] = step
        columns.append((f(x + dx) - f(x - dx)) / (2 * step))
    return np.stack(columns, axis=-1)


def test_joint_strain_derivatives(rng):
    for dof in (2, 3):
        q = rng.normal(scale=0.4, size=(7, dof))
        psi, dpsi, d2psi = joint_strain(q, order=2)
        for k in range(len(q)):
            fd = central(lambda x, k=k: joint_strain(x[None], order=0)[0][0], q[k])
            assert_close_to_fd(dpsi[k], fd, f"dpsi/dq (dof={dof})")
            fd2 = central(lambda x, k=k: joint_strain(x[None], order=1)[1][0], q[k])
            assert_close_to_fd(d2psi[k], fd2, f"d2psi/dq2 (dof={dof})")


def test_joint_strain_is_quaternion_vector():
    from scipy.spatial.transform import Rotation

    q = np.array([[0.3, -0.2, 0.5], [1.0, 0.4, -0.7]])
    quaternion = Rotation.from_euler("XYZ", q).as_quat()  # intrinsic x-y-z, (x, y, z, w)
    np.testing.assert_allclose(joint_strain(q, 0)[0], 2 * quaternion[:, :3], atol=1e-14)


@pytest.fixture
def setting(frictional_chain):
    chain = frictional_chain
    loads = [
        PointLoad(0.0237, force=[0.05, -0.1, 0.02], moment=[1e-3, 0, 2e-3]),
        PointLoad(0.06, force=[0.0, 0.1, -0.1], moment=[0, 1e-3, 0], follower=True),
    ]
    return chain, [0.7, 0.4], loads


def test_tangent_matches_finite_differences(setting, rng):
    chain, tensions, loads = setting
    solver = StaticsSolver(chain)
    problem = solver.problem(tensions, loads, gravity=[0, -9.81, 0])
    q = rng.normal(scale=0.1, size=chain.nv)
    tangent = solver.residual(q, problem, tangent=True)[1]
    fd = central(lambda x: solver.residual(x, problem, tangent=False)[0], q)
    assert_close_to_fd(tangent, fd, "tangent dr/dq")


@pytest.fixture
def equilibrium(setting):
    chain, tensions, loads = setting
    return chain.solve_statics(tensions, loads[:1], gravity=[0, -9.81, 0])


def resolve(eq, tensions=None, loads=None):
    solver = StaticsSolver(eq.chain, tolerance=1e-13)
    return solver.solve(
        eq.tensions if tensions is None else tensions,
        eq.loads if loads is None else loads,
        gravity=eq.gravity,
        q0=np.array(eq.q),
    ).q


def test_tension_sensitivity(equilibrium):
    eq = equilibrium
    fd = central(lambda T: resolve(eq, tensions=T), np.array(eq.tensions))
    assert_close_to_fd(eq.tension_sensitivity(), fd, "dq/dT")


def test_force_and_moment_sensitivity(equilibrium):
    eq = equilibrium
    load = eq.loads[0]
    fd = central(
        lambda f: resolve(eq, loads=[PointLoad(load.arc_length, f, load.moment)]),
        np.array(load.force),
    )
    assert_close_to_fd(eq.force_sensitivity([load.arc_length])[0], fd, "dq/df")
    fd = central(
        lambda m: resolve(eq, loads=[PointLoad(load.arc_length, load.force, m)]),
        np.array(load.moment),
    )
    assert_close_to_fd(eq.moment_sensitivity([load.arc_length])[0], fd, "dq/dm")


def test_arc_length_sensitivity(equilibrium):
    eq = equilibrium
    load = eq.loads[0]
    fd = central(
        lambda s: resolve(eq, loads=[PointLoad(s[0], load.force, load.moment)]),
        np.array([load.arc_length]),
    )[:, 0]
    assert_close_to_fd(eq.arc_length_sensitivity(0), fd, "dq/ds")
    # And the Jacobian rate itself.
    from models import Configuration

    def jacobian_at(x):
        return Configuration(eq.chain, eq.q).position_jacobians([x[0]])[0]

    rate = eq.position_jacobian_rates([load.arc_length])[0]
    assert_close_to_fd(rate, central(jacobian_at, np.array([load.arc_length]))[..., 0], "dJ/ds")


def test_shape_jacobians(equilibrium):
    eq = equilibrium
    chain = eq.chain
    s = np.array([0.0, 0.004, 0.0237, 0.05, chain.catheter.length])

    def shape(q, kind):
        from models import Configuration

        return getattr(Configuration(chain, q), kind)(s)

    q = np.array(eq.q)
    assert_close_to_fd(
        eq.position_jacobians(s), central(lambda x: shape(x, "positions"), q), "dp/dq"
    )
    assert_close_to_fd(
        eq.curvature_jacobians(s), central(lambda x: shape(x, "curvatures"), q), "du/dq"
    )
    # Angular Jacobian: dR/dq_i R^T = hat(omega_i).
    dR = central(lambda x: shape(x, "rotations"), q)  # (N, 3, 3, nv)
    omega = eq.rotation_jacobians(s)
    R = eq.rotations(s)
    skew = np.einsum("nabi,ncb->naci", dR, R)
    numeric = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1)
    assert_close_to_fd(omega, numeric, "angular Jacobian")
