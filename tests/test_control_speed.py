"""The controller step's speed-ups give the same numbers as the direct formulations.

Recorded steps of the force regulation and the vessel (``tests/control_steps.py``) replayed
against the commands of the formulation before the speed-ups; the horizon QP's cached
assembly (constant rows and Hessian parts built once per structure) against the assembly
written out here term by term; DAQP called directly against DAQP through qpsolvers.
"""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from observer.control.horizon_qp import _SLACK_LINEAR, _SLACK_QUADRATIC, HorizonQP, QPData
from tests.control_steps import DATA, RUNS, decode, replay

N, N_U = 10, 5  # horizon, inputs (four tensions and the insertion)


@pytest.fixture(scope="module")
def recorded() -> dict[str, np.ndarray]:
    with np.load(DATA) as data:
        return dict(data)


@pytest.mark.parametrize("run", sorted(RUNS))
def test_recorded_steps_replay_to_the_recorded_commands(recorded, run):
    """Every step's command, status and predicted tip path as recorded, within rounding.

    The recorded commands come from the formulation before the speed-ups (a kinematics pass
    per use, dr/dT apart, per-point responses, the QP rebuilt every step through qpsolvers).
    On this machine the replay is bitwise the same; elsewhere BLAS may round differently:
    1e-9 N and 1e-11 m are far below anything one step feels. (Bitwise matters for the
    closed-loop figures: a 1e-14 N change of the commands flips the observer's estimate of
    a phantom contact 2.43 s into the vessel run and moves its RMSE from 0.16 to 0.30 mm.)
    """
    build, _ = RUNS[run]
    controller = build().controller
    got = replay(controller, decode(recorded, run))
    expected = {key: recorded[f"{run}/expected.{key}"] for key in got}
    n_t = controller.layout.n_tendons
    np.testing.assert_array_equal(got["statuses"], expected["statuses"])
    np.testing.assert_array_equal(got["held"], expected["held"])  # the same contacts held
    np.testing.assert_allclose(
        got["commands"][:, :n_t], expected["commands"][:, :n_t], rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(
        got["commands"][:, n_t:], expected["commands"][:, n_t:], rtol=0, atol=1e-11
    )
    np.testing.assert_allclose(got["tips"], expected["tips"], rtol=0, atol=1e-10)
    if run == "vessel":  # the replay covers steps with body contacts held
        assert np.count_nonzero(got["held"] >= 2) >= 40


def _data(rng: np.random.Generator, distal: str, n_body: int, position: bool) -> QPData:
    """A step's QP data with random numbers of the sizes a vessel step has.

    ``distal``: ``"none"`` (no distal contact), ``"limited"`` (its force bounded and
    regulated) or ``"unlimited"`` (regulated, no limit); ``n_body`` body contacts.
    """
    u_bar = rng.uniform(0.0, 2.0, N_U)
    scale = rng.uniform(0.05, 0.2, N_U)
    force0 = None if distal == "none" else float(rng.uniform(0.1, 0.3))
    return QPData(
        u_bar=u_bar,
        u_last=u_bar + rng.uniform(-1.0, 1.0, N_U) * scale,
        scale=scale,
        lower=np.zeros(N_U),
        upper=np.full(N_U, 5.0),
        y0=rng.normal(0.0, 0.01, 3),
        tip_jacobian=rng.normal(0.0, 1e-3, (3, N_U)),
        tip_offsets=rng.normal(0.0, 1e-4, (N, 3)),
        targets=rng.normal(0.0, 0.01, (N, 3)) if position else None,
        position_weight=np.full(3, 1e8),
        force0=force0,
        force_gradient=rng.normal(0.0, 0.1, N_U),
        force_offsets=rng.normal(0.0, 0.01, N),
        force_targets=None if force0 is None or position else np.full(N, 0.2),
        force_weight=2.5e5,
        force_limit=np.inf if distal == "unlimited" else 0.4,
        move_weight=rng.uniform(1e-3, 30.0, N_U),
        tension_cost=np.r_[rng.uniform(0.0, 10.0, 4), 0.0],
        body_forces0=rng.uniform(0.0, 0.3, n_body),
        body_gradients=rng.normal(0.0, 0.1, (n_body, N_U)),
        body_limits=np.full(n_body, 0.4),
    )


def _direct(data: QPData):  # noqa: ANN202
    """The horizon QP written out term by term (the module docstring of horizon_qp)."""
    n = N_U
    sigma = data.scale
    n_slack = N if data.force_groups else 0
    size = N * n + n_slack
    D = np.eye(N * n) - np.eye(N * n, k=-n)
    delta0 = (data.u_last - data.u_bar) / sigma
    Js, gs = data.tip_jacobian * sigma, data.force_gradient * sigma
    P, q = np.zeros((size, size)), np.zeros(size)
    P[: N * n, : N * n] = 2.0 * D.T @ np.diag(np.tile(data.move_weight, N)) @ D
    block = np.zeros((n, n))
    if data.targets is not None:
        block += 2.0 * Js.T @ np.diag(data.position_weight) @ Js
        error = data.y0 + data.tip_offsets - data.targets
        q[: N * n] += np.concatenate([2.0 * Js.T @ (data.position_weight * e) for e in error])
    if data.force0 is not None and data.force_targets is not None:
        block += 2.0 * data.force_weight * np.outer(gs, gs)
        error = data.force0 + data.force_offsets - data.force_targets
        q[: N * n] += np.concatenate([2.0 * data.force_weight * e * gs for e in error])
    P[: N * n, : N * n] += np.kron(np.eye(N), block)
    q[:n] -= 2.0 * data.move_weight * delta0
    q[: N * n] += np.tile(data.tension_cost * sigma, N)
    rates = np.hstack([D, np.zeros((N * n, n_slack))])
    G, h = np.vstack([rates, -rates]), np.ones(2 * N * n)
    h[:n] += delta0
    h[N * n : N * n + n] -= delta0
    if n_slack:
        P[N * n :, N * n :] = 2.0 * _SLACK_QUADRATIC * data.force_weight * np.eye(N)
        limits = [data.force_limit, *data.body_limits]
        largest = max([1.0, *(x for x in limits if np.isfinite(x))])
        q[N * n :] = _SLACK_LINEAR * data.force_weight * largest
        gradients, bounds = [], []
        if data.limits_distal:
            gradients.append(gs)
            bounds.append(data.force_limit - data.force0 - data.force_offsets)
        for g, f, limit in zip(data.body_gradients, data.body_forces0, data.body_limits):
            gradients.append(g * sigma)
            bounds.append(np.full(N, limit - f))
        for g, b in zip(gradients, bounds):
            G = np.vstack([G, np.hstack([np.kron(np.eye(N), g), -np.eye(N)])])
            h = np.concatenate([h, b])
    low = np.tile((data.lower - data.u_bar) / sigma, N)
    high = np.tile((data.upper - data.u_bar) / sigma, N)
    if n_slack:
        low, high = np.r_[low, np.zeros(N)], np.r_[high, np.full(N, 1e9)]
    return P, q, G, h, low, high


STRUCTURES = [
    ("none", 0, True),  # free space
    ("limited", 0, False),  # force regulation
    ("limited", 2, True),  # the vessel: distal and body contacts
    ("none", 3, True),  # body contacts only
    ("unlimited", 1, False),
]


@pytest.mark.parametrize(("distal", "n_body", "position"), STRUCTURES)
def test_cached_assembly_matches_the_direct_formulation(distal, n_body, position):
    rng = np.random.default_rng(3)
    qp = HorizonQP(N, N_U, "osqp" if "osqp" in qpsolvers.available_solvers else None)
    for trial in range(3):  # the cached parts reused across steps of one structure
        data = _data(rng, distal, n_body, position)
        if trial == 2:  # new weights: the cached Hessian part is rebuilt
            data.move_weight = data.move_weight * 2.0
        n_slack = N if data.force_groups else 0
        names = ("P", "q", "G", "h", "lb", "ub")
        for name, ours, direct in zip(names, qp._assemble(data, n_slack), _direct(data)):
            assert ours.shape == direct.shape, name
            # Summation orders differ (products by diagonal matrices, kron): rounding only.
            scale = max(float(np.max(np.abs(direct))), 1.0)
            np.testing.assert_allclose(ours, direct, rtol=0, atol=1e-12 * scale, err_msg=name)


@pytest.mark.skipif("daqp" not in qpsolvers.available_solvers, reason="daqp not installed")
@pytest.mark.parametrize(("distal", "n_body", "position"), STRUCTURES)
def test_daqp_called_directly_solves_as_through_qpsolvers(distal, n_body, position):
    rng = np.random.default_rng(4)
    qp = HorizonQP(N, N_U, "daqp")
    for _ in range(3):
        data = _data(rng, distal, n_body, position)
        n_slack = N if data.force_groups else 0
        P, q, G, h, low, high = qp._assemble(data, n_slack)
        initial = qp._warm_start(data, n_slack)
        ours = qp._solve_daqp(P, q, G, h, low, high, initial)
        theirs = qpsolvers.solve_qp(P, q, G, h, lb=low, ub=high, solver="daqp", initvals=initial)
        assert ours is not None and theirs is not None
        np.testing.assert_array_equal(ours, theirs)  # the same arrays reach DAQP
        qp.solve(data)  # the next trial warm-starts from this one


def test_controller_problem_is_the_statics_problem():
    """The controller's unvalidated point-force problem equals the statics' field by field."""
    from models import StaticsSolver, presets
    from observer.control.prediction import point_force_problem

    catheter = presets.back2016()
    chain = catheter.discretize(30)
    solver = StaticsSolver(chain)
    tensions = np.array([1.0, 0.0, 0.5, 0.2])
    # The tip, a point on a joint, one on the base stub (at 0): the three branches.
    arc_lengths = np.array([catheter.length, chain.joint_arc_lengths[3], 0.0])
    forces = np.array([[0.1, 0.0, 0.0], [0.0, -0.05, 0.01], [0.02, 0.0, 0.0]])
    ours = point_force_problem(chain, tensions, arc_lengths, forces)
    theirs = solver.point_force_problem(tensions, arc_lengths, forces)
    for name in theirs.__dataclass_fields__:
        a, b = getattr(ours, name), getattr(theirs, name)
        if isinstance(b, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=name)
            assert a.dtype == b.dtype, name
        else:
            assert a == b, name
    for name in ("order", "count_distal", "has_follower", "has_couples", "conservative"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name), err_msg=name)
