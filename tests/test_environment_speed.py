"""The simulator's shortcuts change its speed, not its states.

Each shortcut of the contact simulation (the start extrapolated from the last states, the
contact states tried as equations on the candidates they involve before the QP, the sample
points of 1-Lipschitz obstacles not queried again while they stay far) is switched off here,
and the same scenario stream must give the same states: shapes within 1e-9 m, contact forces
within 1e-6 of the largest, the same contacts sliding. The states are converged to 1e-8 in
joint angles and relative force changes, so the two runs can differ by about that, not more.
The extrapolation weights are checked on polynomials they must reproduce exactly, and the
Newton matrix's factorizations against dense solves.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg.lapack

from models import (
    Catheter,
    Configuration,
    Environment,
    PointLoad,
    Section,
    StaticsSolver,
    StructuredTangent,
    Tendon,
    Vessel,
    contact_stability,
    scenarios,
    simulation_memory,
)
from models import candidates as candidates_module
from models import simulator as simulator_module
from models.contact_step import ContactStep
from models.newton_matrix import NewtonMatrix
from models.predictor import extrapolation_weights
from models.simulator import ContactSimulator

#: Shape agreement of two runs [m]: converged joint angles agree to ~1e-8 rad, which moves
#: points on a ~0.1 m catheter by ~1e-9 m.
SHAPE_TOLERANCE = 1e-9
#: Force agreement relative to the largest contact force [-]: forces converge to a relative
#: change of 1e-8 per iteration (the step tolerance), far below this.
FORCE_TOLERANCE = 1e-6


def run(scenario: scenarios.Scenario) -> list:
    """Tip positions, contact forces and sliding flags of every state of a stream."""
    scenario.reset()
    out = []
    for _, state in scenario.run(scenario.simulator()):
        contacts = [(c.arc_length, c.force, c.sliding) for c in state.contacts]
        out.append((state.equilibrium.tip_position, contacts))
    return out


def assert_same(fast: list, plain: list, what: str) -> None:
    assert len(fast) == len(plain)
    largest = max((np.linalg.norm(c[1]) for _, cs in plain for c in cs), default=1.0)
    for step, ((tip_a, contacts_a), (tip_b, contacts_b)) in enumerate(zip(fast, plain)):
        np.testing.assert_allclose(
            tip_a, tip_b, rtol=0, atol=SHAPE_TOLERANCE, err_msg=f"{what}: tip at step {step}"
        )
        assert len(contacts_a) == len(contacts_b), f"{what}: contacts at step {step}"
        for a, b in zip(contacts_a, contacts_b):
            assert a[0] == pytest.approx(b[0], abs=1e-12), f"{what}: arc length at {step}"
            np.testing.assert_allclose(
                a[1], b[1], rtol=0, atol=FORCE_TOLERANCE * largest, err_msg=f"{what}: {step}"
            )
            assert a[2] == b[2], f"{what}: sliding at step {step}"


STREAMS = {
    "press_wall": lambda: scenarios.press_wall(steps=16),
    "moving_wall": lambda: scenarios.moving_wall(periods=0.5, steps_per_period=24),
    "vessel_insertion": lambda: scenarios.vessel_insertion(steps=12),
    "atrium": lambda: scenarios.atrium(steps=21),
}


def count_evaluations(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the statics evaluations from here on: a one-element list, the count so far."""
    evaluations = [0]
    evaluate = StaticsSolver.evaluate

    def counted(self: StaticsSolver, *args: object, **kwargs: object):  # noqa: ANN202
        evaluations[0] += 1
        return evaluate(self, *args, **kwargs)

    monkeypatch.setattr(StaticsSolver, "evaluate", counted)
    return evaluations


@pytest.mark.parametrize("name", sorted(STREAMS))
def test_prediction_changes_no_state(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    fast = run(STREAMS[name]())
    monkeypatch.setattr(ContactSimulator, "_predicted", lambda *_: None)
    assert_same(fast, run(STREAMS[name]()), f"{name}, with and without prediction")


@pytest.mark.parametrize("name", ["press_wall", "moving_wall"])
def test_known_states_change_no_state(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    fast = run(STREAMS[name]())
    monkeypatch.setattr(ContactStep, "known_set_step", lambda *_: None)
    assert_same(fast, run(STREAMS[name]()), f"{name}, with and without the known-state step")


@pytest.mark.parametrize("name", ["moving_wall", "vessel_insertion"])
def test_stall_fallback_changes_no_state(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A stalled call goes on with the QP's steps only: the same states where it engages.

    In use it engages from the eighth iteration on, where the contact set cycles (a sample
    with a vanishing force joining and leaving, the known-state and QP steps undoing each
    other). Here it engages from the first iteration whose residual did not halve, on
    streams that never stall, and must reach the same states.
    """
    fast = run(STREAMS[name]())
    monkeypatch.setattr(simulator_module, "_CYCLE_START", 0)
    stalled = [0]
    qp_only = ContactStep.contact_step

    def counted(self: ContactStep, *args: object, **kwargs: object):  # noqa: ANN202
        stalled[0] += bool(args[5].get("qp_only"))  # the directions
        return qp_only(self, *args, **kwargs)

    monkeypatch.setattr(ContactStep, "contact_step", counted)
    assert_same(fast, run(STREAMS[name]()), f"{name}, QP-only steps after a stall")
    assert stalled[0] > 0  # the fallback did run


def test_refined_qp_step_changes_no_state(monkeypatch: pytest.MonkeyPatch) -> None:
    """The QP's contact states solved again as equations: the same states, fewer evaluations.

    The vessel stream of the benchmark (48 steps: its sliding contacts move from sample to
    sample, so the QP decides often); switched off, the QP's step (Tresca bound lagging) is
    taken.
    """
    evaluations = count_evaluations(monkeypatch)
    stream = lambda: scenarios.vessel_insertion(steps=48)  # noqa: E731
    fast = run(stream())
    fast_count, evaluations[0] = evaluations[0], 0
    monkeypatch.setattr(ContactStep, "refined_step", lambda *_: None)
    assert_same(fast, run(stream()), "vessel, with and without the refined QP step")
    assert fast_count < evaluations[0], (fast_count, evaluations[0])


def test_query_pruning_changes_no_state(monkeypatch: pytest.MonkeyPatch) -> None:
    fast = run(STREAMS["vessel_insertion"]())
    monkeypatch.setattr(candidates_module, "_LIPSCHITZ", ())
    assert_same(fast, run(STREAMS["vessel_insertion"]()), "vessel, with and without pruning")


def test_penetration_search_pruning_changes_no_state(monkeypatch: pytest.MonkeyPatch) -> None:
    """The step-shortening search queries only points its bounds do not clear.

    Without the call's query bounds every sample point is queried at every trial step; the
    states must be the same, with fewer points queried.
    """
    rows = [0]
    deepest = candidates_module.CandidateSearch._deepest

    def counted(self, points, active, allowed, seen):  # noqa: ANN001, ANN202
        query = Vessel.query

        def counting(obstacle: Vessel, asked: np.ndarray):  # noqa: ANN202
            rows[0] += len(asked)
            return query(obstacle, asked)

        monkeypatch.setattr(Vessel, "query", counting)
        try:
            return deepest(self, points, active, allowed, seen)
        finally:
            monkeypatch.setattr(Vessel, "query", query)

    monkeypatch.setattr(candidates_module.CandidateSearch, "_deepest", counted)
    fast = run(STREAMS["vessel_insertion"]())
    pruned, rows[0] = rows[0], 0
    monkeypatch.setattr(
        candidates_module.CandidateSearch,
        "_deepest",
        lambda self, points, active, allowed, seen: counted(self, points, active, allowed, None),
    )
    assert_same(fast, run(STREAMS["vessel_insertion"]()), "vessel, with and without the bounds")
    assert 0 < pruned < rows[0], (pruned, rows[0])


@pytest.mark.parametrize("name", ["vessel_insertion", "atrium"])
def test_definite_stiffness_shortcut_changes_no_state(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A stiffness definite on every motion is accepted without the contacts' projection.

    Switched off, every state goes through the null space of the contact rows; the states
    must be the same, and the shortcut must have been taken (else it is dead code).
    """
    taken = []
    definite = contact_stability._definite_with_margin

    def counted(H: np.ndarray) -> bool:
        taken.append(definite(H))
        return taken[-1]

    monkeypatch.setattr(contact_stability, "_definite_with_margin", counted)
    fast = run(STREAMS[name]())
    assert any(taken), name
    monkeypatch.setattr(contact_stability, "_definite_with_margin", lambda _: False)
    assert_same(fast, run(STREAMS[name]()), f"{name}, with and without the shortcut")


def test_shortcuts_take_fewer_iterations(monkeypatch: pytest.MonkeyPatch) -> None:
    """The prediction saves Newton iterations on a ramp (else it is dead code)."""

    def iterations() -> int:
        scenario = STREAMS["press_wall"]()
        return sum(state.iterations for _, state in scenario.run(scenario.simulator()))

    fast = iterations()
    monkeypatch.setattr(ContactSimulator, "_predicted", lambda *_: None)
    assert fast < iterations()


def test_exit_relative_prediction_saves_iterations(monkeypatch: pytest.MonkeyPatch) -> None:
    """With insertion, the start moved along with the introducer's exit saves iterations."""
    # The benchmark's vessel stream (48 steps); in 12 steps, four times longer, it gains nothing.
    streams = {"atrium": STREAMS["atrium"], "vessel": lambda: scenarios.vessel_insertion(steps=48)}

    def iterations(name: str) -> int:
        scenario = streams[name]()
        return sum(state.iterations for _, state in scenario.run(scenario.simulator()))

    fast = {name: iterations(name) for name in streams}
    monkeypatch.setattr(simulation_memory, "exit_relative", lambda q, *_: q)
    plain = {name: iterations(name) for name in fast}
    assert all(fast[name] < plain[name] for name in fast), (fast, plain)


def test_exit_relative_moves_the_bending_profile() -> None:
    """Angles of a curvature profile fixed relative to the exit, moved with the exit.

    Each joint bends over the free part of its segment (the exit's joint over the part out of
    the introducer, the joints inside not at all), its curvature at that part's middle. A
    curvature linear in the distance from the exit is reproduced exactly by the linear
    interpolation (rounding only), away from the two ends where it is held.
    """
    chain = scenarios.vessel_insertion(steps=2).simulator().chain
    bounds = chain.segment_bounds
    slope = np.array([3.0, -2.0, 1.0])[: chain.dof_per_joint]  # [1/m^2] per joint direction

    def angles(exit_arc_length: float) -> tuple[np.ndarray, np.ndarray]:
        start = np.maximum(bounds[:-1], exit_arc_length)
        free = np.maximum(bounds[1:] - start, 0.0)  # bending length of each joint [m]
        distance = 0.5 * (start + bounds[1:]) - exit_arc_length  # of its middle [m]
        curvature = distance[:, None] * slope  # [1/m]
        return (curvature * free[:, None]).ravel(), distance

    # Both exits inside a segment (not on a bound), the exit's joint bending over part of it.
    then, now = 0.0041, 0.0013
    assert not np.isin([then, now], bounds).any()
    q_then, distance_then = angles(then)
    q_now, distance_now = angles(now)
    moved = simulation_memory.exit_relative(q_then, then, now, chain)
    bent = distance_then >= 0.0
    inner = (distance_now >= distance_then[bent].min()) & (distance_now <= distance_then.max())
    mask = np.repeat(inner, chain.dof_per_joint)
    assert mask.sum() > 0.8 * mask.size
    np.testing.assert_allclose(moved[mask], q_now[mask], rtol=0, atol=1e-15)
    # The joints still inside the introducer get no bending.
    inside = np.repeat(bounds[1:] <= now, chain.dof_per_joint)
    assert np.all(moved[inside] == 0.0)
    assert simulation_memory.exit_relative(q_then, then, then, chain) is q_then


def test_exit_relative_exit_on_a_segment_bound() -> None:
    """An exit a rounding error below a segment bound: its joint bends over the stiffness floor.

    The simulator stiffens the exit's joint by its segment over the part out of the
    introducer, at least 1e-9 of the length; its tiny angle divided by that part is an
    ordinary curvature, not one 1e9 times larger.
    """
    chain = scenarios.vessel_insertion(steps=2).simulator().chain
    bound = chain.segment_bounds[12]
    then = np.nextafter(bound, 0.0)  # the exit's joint (segment 11) has one ulp out
    assert then < bound
    floor = 1e-9 * chain.catheter.length
    d = chain.dof_per_joint
    q = np.zeros(chain.nv)
    q[11 * d : 11 * d + d] = 2.0 * floor  # curvature 2 [1/m] over the floor
    q[12 * d :] = 2.0 * np.repeat(chain.segment_lengths[12:], d)
    moved = simulation_memory.exit_relative(q, then, bound - 0.4e-3, chain)
    assert np.abs(moved).max() <= 2.0 * chain.segment_lengths.max() * (1 + 1e-12)


def test_extrapolation_reproduces_polynomials() -> None:
    rng = np.random.default_rng(3)
    direction = rng.normal(size=5)
    base = rng.normal(size=5)
    # Steps of different lengths along one line: s = 0 (latest), -1, -1.6; next at 0.7.
    s = np.array([0.0, -1.0, -1.6])
    drives = [base + si * direction for si in s]
    target = base + 0.7 * direction
    linear = extrapolation_weights(drives[:2], target)
    quadratic = extrapolation_weights(drives, target)
    assert linear is not None and quadratic is not None
    assert linear @ (2.0 + 3.0 * s[:2]) == pytest.approx(2.0 + 3.0 * 0.7, rel=1e-12)
    values = 1.0 - 2.0 * s + 0.5 * s**2
    assert quadratic @ values == pytest.approx(1.0 - 1.4 + 0.5 * 0.49, rel=1e-12)
    assert quadratic.sum() == pytest.approx(1.0, rel=1e-12)


def test_cubic_extrapolation_reproduces_cubics() -> None:
    """Four drives on a line (uneven steps): the cubic through them, exactly.

    A fourth step far out of ratio with the last one leaves the parabola.
    """
    rng = np.random.default_rng(4)
    direction, base = rng.normal(size=4), rng.normal(size=4)
    s = np.array([0.0, -1.0, -1.7, -2.5])
    drives = [base + si * direction for si in s]
    weights = extrapolation_weights(drives, base + 0.8 * direction)
    assert weights is not None and len(weights) == 4

    def cubic(x: np.ndarray | float) -> np.ndarray | float:
        return 0.3 - x + 2.0 * x**2 - 0.7 * x**3

    assert weights @ cubic(s) == pytest.approx(cubic(0.8), rel=1e-12)
    drives[3] = base - 6.0 * direction  # a step of 4.3 after one of 1: out of ratio
    weights = extrapolation_weights(drives, base + 0.8 * direction)
    assert weights is not None and len(weights) == 3


def test_cubic_prediction_saves_evaluations(monkeypatch: pytest.MonkeyPatch) -> None:
    """On a tension ramp, the start through four states: the same states, fewer evaluations.

    Switched off, the prediction uses three states (the parabola) for shapes and forces.
    """
    evaluations = count_evaluations(monkeypatch)
    stream = lambda: scenarios.press_wall(steps=31)  # noqa: E731
    fast = run(stream())
    fast_count, evaluations[0] = evaluations[0], 0
    weights = simulation_memory.extrapolation_weights
    monkeypatch.setattr(
        simulation_memory, "extrapolation_weights", lambda drives, d: weights(drives[:3], d)
    )
    assert_same(fast, run(stream()), "press_wall, cubic and parabolic starts")
    assert fast_count < evaluations[0], (fast_count, evaluations[0])


def test_frictionless_start_forces_on_the_normals() -> None:
    """A start's force on a frictionless wall is turned onto the normal, its size kept.

    Forces on walls with friction, pulling ones and keys without a candidate stay as given.
    """
    walls = [Vessel([[0, 0, 0], [0, 0, 0.1]], 3e-3), Vessel([[0, 0, 0], [0, 0, 0.1]], 3e-3, 0.2)]
    chain = scenarios.atrium(steps=2).simulator().chain
    search = candidates_module.CandidateSearch(
        Environment(walls), chain, chain.joint_arc_lengths, 1e-3
    )
    normal = np.array([0.6, 0.0, 0.8])
    point = np.zeros(3)
    pushing = np.array([0.61, 0.02, 0.79])  # about along the normal
    geometry = {(3, 0): (point, 0.0, normal), (3, 1): (point, 0.0, normal)}
    geometry[(4, 0)] = (point, 0.0, normal)
    forces = {(3, 0): pushing, (3, 1): pushing, (4, 0): -pushing, (5, 0): pushing}
    out = search.frictionless_on_normals(forces, geometry)
    np.testing.assert_allclose(out[(3, 0)], np.linalg.norm(pushing) * normal, rtol=0, atol=1e-15)
    for key in [(3, 1), (4, 0), (5, 0)]:  # with friction, pulling, no candidate
        assert out[key] is forces[key]


@pytest.mark.slow
def test_frictionless_start_saves_evaluations(monkeypatch: pytest.MonkeyPatch) -> None:
    """The atrium in 1001 steps (4 ms): the same states, fewer evaluations.

    Without the turn the first Newton step from an extrapolated start often lands about as
    far from the state as it began (2420 evaluations, 2037 with it, when written).
    """
    evaluations = count_evaluations(monkeypatch)
    stream = lambda: scenarios.atrium(steps=1001)  # noqa: E731
    fast = run(stream())
    fast_count, evaluations[0] = evaluations[0], 0
    monkeypatch.setattr(
        candidates_module.CandidateSearch, "frictionless_on_normals", lambda _, f, g: f
    )
    assert_same(fast, run(stream()), "atrium, start forces turned or not")
    assert fast_count < 0.9 * evaluations[0], (fast_count, evaluations[0])


def test_extrapolation_refuses_other_directions() -> None:
    drives = [np.array([1.0, 0.0]), np.array([0.0, 0.0])]
    assert extrapolation_weights(drives, np.array([2.0, 1e-3])) is None  # off the line
    assert extrapolation_weights(drives, np.array([0.5, 0.0])) is None  # backwards
    assert extrapolation_weights(drives, np.array([1.0, 0.0])) is None  # no change
    assert extrapolation_weights(drives, np.array([3.5, 0.0])) is None  # too far ahead
    assert extrapolation_weights(drives[:1], np.array([2.0, 0.0])) is None  # one state
    assert extrapolation_weights(drives, np.array([2.0, 0.0, 0.0])) is None  # shapes
    weights = extrapolation_weights(drives, np.array([2.0, 0.0]))
    assert weights is not None
    np.testing.assert_allclose(weights, [2.0, -1.0])


def _tangent(rng: np.random.Generator, friction: float, definite: bool):  # noqa: ANN202
    """A statics tangent of a 13-link chain at a random shape (unsymmetric with friction)."""
    catheter = Catheter(
        name="test",
        length=0.08,
        outer_diameter=3e-3,
        sections=(Section(length=0.08, bending_stiffness=4e-4, torsional_stiffness=3e-4),),
        tendons=(Tendon(1.2e-3, 0.3, friction_coefficient=friction),),
    )
    solver = StaticsSolver(catheter.discretize(13))
    # A tip load that buckles the chain (indefinite) or a small one (definite) [N].
    force = [0.0, 0.0, -0.01 if definite else -2.0]
    problem = solver.problem([0.3], [PointLoad(0.08, force=force)])
    q = rng.normal(scale=0.02, size=solver.chain.nv)
    tangent = solver.evaluate(q, problem).tangent
    assert tangent is not None
    return tangent


@pytest.mark.parametrize("friction", [0.0, 0.1])
@pytest.mark.parametrize("definite", [True, False])
def test_newton_matrix_solves_like_the_tangent(friction: float, definite: bool) -> None:
    rng = np.random.default_rng(7)
    tangent = _tangent(rng, friction, definite)
    dense = tangent.dense()
    assert tangent.symmetric == (friction == 0.0)
    newton = NewtonMatrix(tangent)
    rhs = rng.normal(size=(tangent.size, 4))
    for symmetric_part in (False, True):
        for shift in (0.0, 1e-2):
            matrix = 0.5 * (dense + dense.T) if symmetric_part else dense
            matrix = matrix + shift * np.abs(np.diag(matrix)).max() * np.eye(len(matrix))
            reference = np.linalg.solve(matrix, rhs)
            solved = newton.factor(shift, symmetric_part).solve(rhs)
            # Rounding of two factorizations of one matrix, amplified by its condition.
            bound = 1e-12 * np.linalg.cond(matrix) * np.abs(reference).max()
            assert np.abs(solved - reference).max() <= bound, (symmetric_part, shift)
    # The Cholesky outcome of the unshifted symmetric tangent is its definiteness, and with a
    # margin of 1e-12 of its scale the stability test's quick accept.
    if tangent.symmetric:
        assert newton.positive_definite == tangent.factor_checked()[1] == definite
        symmetric = 0.5 * (dense + dense.T)
        margin = 1e-12 * np.abs(np.diag(symmetric)).max()
        eigenvalues = np.linalg.eigvalsh(symmetric - margin * np.eye(len(dense)))
        assert newton.definite_with_margin == (eigenvalues[0] > 0.0) == definite
    else:
        assert newton.positive_definite is None
        assert newton.definite_with_margin is None


@pytest.mark.parametrize(("lower", "upper"), [(0, 0), (4, 0), (0, 3), (5, 2)])
def test_dense_tangent_entry_by_entry(lower: int, upper: int) -> None:
    """StructuredTangent.dense (masked copies) against its definition, entry by entry."""
    rng = np.random.default_rng(5)
    n, d = 6, 3
    blocks = rng.normal(size=(n, d, d))
    U, V = rng.normal(size=(n, d, lower)), rng.normal(size=(n, d, lower))
    W, Z = rng.normal(size=(n, d, upper)), rng.normal(size=(n, d, upper))
    dense = StructuredTangent(blocks, U, V, W, Z).dense()
    for k in range(n):
        for i in range(n):
            block = dense[k * d : (k + 1) * d, i * d : (i + 1) * d]
            if k > i:
                expected = U[k] @ V[i].T
            elif k < i:
                expected = W[k] @ Z[i].T
            else:
                expected = blocks[k]
            np.testing.assert_allclose(block, expected, rtol=1e-14, atol=1e-14)


def test_sliding_contact_on_a_sphere_is_stable() -> None:
    """The atrium with friction: the tip slides on the wall, and the state is stable.

    Sliding, the tip's friction resists to first order every tangential motion but the one
    along its slip; the stability test held only its normal and called these states buckled
    (from step 25 on, the first sliding one).
    """
    scenario = scenarios.atrium(friction_coefficient=0.2)
    simulator = scenario.simulator()
    sliding = 0
    for time in scenario.times[:28]:
        scenario.move_obstacles(float(time))
        inputs = scenario.inputs(float(time))
        state = simulator.solve(inputs.tensions, inputs.insertion, inputs.roll)
        sliding += any(contact.sliding for contact in state.contacts)
    assert sliding >= 3


def test_an_obstacle_replaced_at_the_same_pose_is_queried_again() -> None:
    """The query bounds carried between calls belong to the obstacle they were queried on.

    A wall far from the tip is replaced, in the environment's list, by another one through the
    same reference point (the same pose), tilted so that the tip would be 0.5 mm inside it:
    the next call must find the contact, as a fresh simulator does (frictionless: no path).
    """
    from models import ContactSimulator, Environment, Plane, presets

    catheter = presets.yaftian()
    point = [6e-3, 0.0, 0.0]  # [m]: 2.8 mm beside the bent tip's surface
    environment = Environment([Plane(point, [-1.0, 0.0, 0.0])])
    simulator = ContactSimulator(catheter, environment, 50)
    assert not simulator.solve([1.0, 0.0]).contacts
    tilt = 0.0835  # [rad]: the tip's surface 0.5 mm inside the tilted wall
    tilted = [-np.cos(tilt), 0.0, -np.sin(tilt)]
    environment.obstacles[0] = Plane(point, tilted)
    state = simulator.solve([1.0, 0.0])
    fresh = ContactSimulator(catheter, Environment([Plane(point, tilted)]), 50).solve([1.0, 0.0])
    assert state.contacts and state.complementarity < 1e-9
    np.testing.assert_allclose(state.total_contact_force, fresh.total_contact_force, atol=1e-9)


def test_closest_point_on_a_vessel_axis_takes_few_iterations(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Points on (or within 1e-7 m of) a constant-radius vessel's centreline.

    There r - |p - c| has a kink at its maximum; the closest-point Newton step replaces ~30
    bisections. Reference: a vessel bent on a circle (a torus, as in test_environment), whose
    distance is r - |p - circle| (the spline deviates from the circle by ~2e-10 m); and the
    same query with the shortcut off (bisection), which must agree to the search's tolerance.
    """
    bend, radius = 0.03, 0.008
    theta = np.linspace(0.0, np.pi, 81)
    vessel = Vessel(
        np.column_stack([bend * np.cos(theta), bend * np.sin(theta), 0 * theta]), radius
    )
    line = vessel._centerline
    rng = np.random.default_rng(5)
    s = rng.uniform(0.1, 0.9, 40) * vessel.length
    off = rng.normal(size=(40, 3)) * np.repeat([0.0, 1e-10, 1e-7, 1e-9], 10)[:, None]
    points = vessel.point_at(s) + off
    calls = [0]
    jet = line._jet

    def counted(sigma: np.ndarray) -> tuple:
        calls[0] += 1
        return jet(sigma)

    monkeypatch.setattr(line, "_jet", counted)
    sigma = line.closest_parameter(points)
    fast_calls = calls[0]
    distance = vessel.query(points).distance
    to_circle = np.hypot(np.hypot(points[:, 0], points[:, 1]) - bend, points[:, 2])
    np.testing.assert_allclose(distance, radius - to_circle, rtol=0, atol=1e-9)
    monkeypatch.setattr(line, "_constant_radius", False)
    calls[0] = 0
    bisected = line.closest_parameter(points)
    # Both stop within ~1e-12 of the parameter range (0.094 m) of the maximizer; on the axis
    # the kink makes the distance exact to that, off it the two are the same stationary point.
    np.testing.assert_allclose(sigma, bisected, rtol=0, atol=1e-12)
    assert fast_calls <= 10 < calls[0], (fast_calls, calls[0])


def test_closest_centerline_point_is_the_general_maximizer() -> None:
    """With a constant radius, Newton on |p - c|^2 / 2 finds the maximizer of r - |p - c|.

    Random points in a bent tube and beyond its ends; the general iteration on r - |p - c|
    (the path of a varying radius) is the reference, to the search's tolerance (1e-12 of the
    parameter range), and the distances match the torus the centreline follows.
    """
    bend, radius = 0.03, 0.008
    theta = np.linspace(0.0, np.pi, 81)
    vessel = Vessel(
        np.column_stack([bend * np.cos(theta), bend * np.sin(theta), 0 * theta]), radius
    )
    line = vessel._centerline
    rng = np.random.default_rng(11)
    s = rng.uniform(-0.1, 1.1, 200) * vessel.length
    inside = np.clip(s, 0.0, vessel.length)
    beyond = (s - inside)[:, None] * vessel.tangent_at(inside)
    points = vessel.point_at(inside) + beyond + rng.uniform(-0.55, 0.55, (200, 3)) * radius
    sigma = line.closest_parameter(points)
    general, lo, hi = line._coarse(points)
    line._maximize(points, general, lo, hi)
    np.testing.assert_allclose(sigma, general, rtol=0, atol=1e-12 * line.parameter_range)
    # Away from the ends, where the closest point may lie on the straight extensions.
    on_arc = (s > 0.1 * vessel.length) & (s < 0.9 * vessel.length)
    to_circle = np.hypot(np.hypot(points[:, 0], points[:, 1]) - bend, points[:, 2])
    distance = vessel.query(points).distance
    np.testing.assert_allclose(distance[on_arc], radius - to_circle[on_arc], rtol=0, atol=1e-9)


@pytest.mark.parametrize("gravity", [None, [0.0, -9.81, 0.0]])
def test_iterate_problem_as_the_statics_builds_it(gravity) -> None:
    # The simulator lays out each iterate's loads from the call's fixed part; the statics
    # builds the same problem from arrays after validating them: every field must agree.
    catheter = Catheter(
        length=0.1,
        outer_diameter=2e-3,
        sections=(Section(length=0.1, bending_stiffness=4e-4, torsional_stiffness=3e-4),),
        tendons=(Tendon(0.7e-3, 0.0),),
    )
    simulator = ContactSimulator(catheter, [], 30, insertion_range=(0.0, 0.02), gravity=gravity)
    loads = [PointLoad(0.03, force=[0.01, 0.0, -0.02], moment=[0.0, 1e-4, 0.0], follower=True)]
    setup = simulator._setup([0.4], 0.013, 0.3, loads)
    forces = {(40, 0): np.array([0.01, 0.0, 0.02]), (7, 1): np.array([0.0, -0.01, 0.003])}
    problem = simulator._problem(forces, setup)
    user = setup.user_arrays
    samples = simulator._samples[[40, 7]]
    f = np.array(list(forces.values())) @ setup.rotation
    expected = simulator._statics._assemble(
        setup.tensions,
        setup.loads,
        np.concatenate([user[0], samples]),
        np.vstack([user[1], f]),
        np.vstack([user[2], np.zeros((2, 3))]),
        np.concatenate([user[3], [False, False]]),
        setup.gravity,
    )
    for field in ("load_arc_lengths", "forces", "couples", "follower", "load_links", "load_along"):
        np.testing.assert_array_equal(getattr(problem, field), getattr(expected, field), field)
    for field in ("order", "count_distal", "tensions"):
        np.testing.assert_array_equal(getattr(problem, field), getattr(expected, field), field)
    if gravity is None:
        assert problem.gravity is None and expected.gravity is None
    else:
        np.testing.assert_array_equal(problem.gravity, expected.gravity)
    assert (problem.has_follower, problem.has_couples) == (True, True)
    assert problem.loads == expected.loads
    np.testing.assert_array_equal(problem.joint_stiffness, setup.stiffness)


def test_free_jacobians_are_the_position_jacobians_columns() -> None:
    # The contact step's Jacobians by the free coordinates only: the same entries as the
    # configuration's full position Jacobians, to the bit.
    scenario = scenarios.vessel_insertion(steps=4)
    simulator = scenario.simulator()
    chain = simulator.chain
    rng = np.random.default_rng(3)
    configuration = Configuration(chain, rng.normal(scale=0.03, size=chain.nv))
    keys = [(0, 0), (17, 0), (len(simulator._samples) - 1, 0), (60, 0)]
    s = simulator._samples[[k[0] for k in keys]]
    for free in (0, 3, 27):
        fast = simulator._contact.free_jacobians(configuration, keys, free)
        full = configuration.position_jacobians(s)[:, :, free:]
        np.testing.assert_array_equal(fast, full, err_msg=f"free from {free}")


def test_no_roll_skips_an_identity_rotation() -> None:
    # Without roll the chain frame is the base frame: skipping the product with the (exact)
    # identity changes no bit of the points or the contact Jacobians.
    from models.simulation_setup import to_world

    scenario = scenarios.vessel_insertion(steps=4)
    simulator = scenario.simulator()
    rng = np.random.default_rng(8)
    points = rng.normal(scale=0.05, size=(30, 3))
    tensions = np.zeros(simulator.catheter.n_tendons)
    setup = simulator._setup(tensions, -0.01, 0.0, ())
    np.testing.assert_array_equal(setup.rotation, np.eye(3))
    shifted = points - [0.0, 0.0, setup.exit_arc_length]
    np.testing.assert_array_equal(to_world(points, setup), shifted @ setup.rotation.T)
    configuration = Configuration(simulator.chain, rng.normal(scale=0.03, size=simulator.chain.nv))
    jac = simulator._contact.free_jacobians(configuration, [(40, 0), (70, 0)], 6)
    np.testing.assert_array_equal(setup.rotation @ jac, jac)
    rolled = simulator._setup(tensions, -0.01, 0.4, ())
    np.testing.assert_allclose(
        to_world(points, rolled), shifted @ rolled.rotation.T, rtol=0, atol=1e-17
    )


def test_shifted_cholesky_decides_as_the_identity_shift() -> None:
    """The stability test's shifted Cholesky decides as that of ``H +- 1e-12 scale I``.

    Seeded symmetric matrices whose smallest eigenvalue sits at, above and below the margin
    (both answers occur), symmetric to the bit and with rounding-level asymmetry.
    """
    rng = np.random.default_rng(11)
    answers = set()
    for trial in range(60):
        basis, _ = np.linalg.qr(rng.normal(size=(30, 30)))
        values = np.exp(rng.uniform(-3.0, 0.0, size=30))
        values[0] = (trial % 5 - 2) * 5e-13 * values.max()  # around the margin
        H = (basis * values) @ basis.T
        exact = 0.5 * (H + H.T)
        for matrix, symmetric in [(exact, True), (H, False)]:
            scale = float(np.max(np.abs(np.diag(matrix))))
            for relative in (-1e-12, 1e-12):
                shifted = matrix + relative * scale * np.eye(len(matrix))
                reference = scipy.linalg.lapack.dpotrf(shifted, lower=1)[1] == 0
                fast = contact_stability._shifted_cholesky_succeeds(matrix, relative, symmetric)
                assert fast == reference, (trial, symmetric, relative)
                answers.add(reference)
    assert answers == {True, False}
