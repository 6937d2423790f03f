"""Steering MPC: input checks, sensitivities against finite differences, constraints in loop."""

from __future__ import annotations

import numpy as np
import pytest

from models import ContactSimulator, Environment, PointLoad, StaticsSolver, presets
from observer import ControlStatus, InputError, ShapeMeasurement, SteeringMPC, TipTarget
from observer.control.actuators import ActuatorLayout
from observer.control.loop import (
    PlantDifferences,
    Reference,
    calibrate_catheter,
    controller_catheter,
    patch_forces,
    plant_catheter,
    run_closed_loop,
)
from observer.control.prediction import PRBPrediction


@pytest.fixture
def catheter():
    return controller_catheter(presets.back2016())


def _shape(tip):
    return ShapeMeasurement(
        arc_lengths=[0.02, 0.05625],
        positions=[[0.0, 0.0, 0.02], tip],
        position_std=1e-4,
    )


STRAIGHT_TIP = [0.0, 0.0, 0.05625]


# ------------------------------------------------------------------------------ bad inputs
@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"horizon": 0}, "horizon"),
        ({"horizon": 2.5}, "horizon"),
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.01}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"tension_bounds": (2.0, 1.0)}, "lower bound"),
        ({"tension_bounds": (-1.0, 1.0)}, "tendons only pull"),
        ({"tension_bounds": 3.0}, "pair"),
        ({"insertion_bounds": (0.01, -0.01)}, "lower bound"),
        ({"tension_rate": 0.0}, "tension_rate"),
        ({"insertion_bounds": (-0.01, 0.01), "insertion_rate": -1.0}, "insertion_rate"),
        ({"roll_rate": 0.0}, "roll_rate"),
        ({"force_limit": 0.0}, "force_limit"),
        ({"force_margin": -0.01}, "force_margin"),
        ({"force_margin": 0.4}, "below force_limit"),
        ({"force_backoff": -1.0}, "force_backoff"),
        ({"force_backoff": 2.0}, "contact_smoothing"),
        ({"qp_solver": "no_such_solver"}, "unknown backend"),
        ({"delay": -1}, "delay"),
    ],
)
def test_bad_settings_are_refused(catheter, options, match):
    with pytest.raises(InputError, match=match):
        SteeringMPC(catheter, n_links=10, **options)


def test_catheter_must_be_a_catheter():
    with pytest.raises(InputError, match="Catheter"):
        SteeringMPC("back2016")


@pytest.mark.parametrize(
    ("target", "match"),
    [
        ({"position": [np.nan, 0.0, 0.05]}, "finite"),
        ({"position": [0.0, 0.05]}, r"\(3,\)"),
        ({"position": np.zeros((4, 3))}, "one per step"),
        ({"force": [0.0, 0.0, 0.0]}, "direction"),
        ({"force": [np.inf, 0.0, 0.0]}, "finite"),
        ({}, "give a position"),
        ({"position": [0, 0, 0.05], "position_weight": [1, -1, 1]}, "position_weight"),
    ],
)
def test_bad_targets_are_refused(catheter, target, match):
    mpc = SteeringMPC(catheter, n_links=10, horizon=5)
    with pytest.raises(InputError, match=match):
        mpc.step(np.zeros(4), _shape(STRAIGHT_TIP), target=TipTarget(**target))


@pytest.mark.parametrize(
    ("tensions", "match"),
    [
        (np.zeros(3), "4 values"),
        ([0.1, 0.0, -0.1, 0.0], ">= 0"),
        ([0.1, np.nan, 0.0, 0.0], "finite"),
    ],
)
def test_bad_tensions_are_refused(catheter, tensions, match):
    mpc = SteeringMPC(catheter, n_links=10, horizon=5)
    with pytest.raises(InputError, match=match):
        mpc.step(tensions, _shape(STRAIGHT_TIP), target=TipTarget(position=STRAIGHT_TIP))


def test_bad_step_arguments_are_refused(catheter):
    mpc = SteeringMPC(catheter, n_links=10, horizon=5)
    target = TipTarget(position=STRAIGHT_TIP)
    with pytest.raises(InputError, match="ShapeMeasurement"):
        mpc.step(np.zeros(4), np.zeros((2, 3)), target=target)
    with pytest.raises(InputError, match="TipTarget"):
        mpc.step(np.zeros(4), _shape(STRAIGHT_TIP), target=STRAIGHT_TIP)
    with pytest.raises(InputError, match="ContactEstimate"):
        mpc.step(np.zeros(4), _shape(STRAIGHT_TIP), target=target, estimate="contact")
    with pytest.raises(InputError, match="insertion"):
        mpc.step(np.zeros(4), _shape(STRAIGHT_TIP), insertion=np.nan, target=target)


# --------------------------------------------------------------------------- sensitivities
def _layout(n_tendons, insertion=False):
    return ActuatorLayout.build(
        n_tendons, (0.0, 5.0), 20.0, (-0.01, 0.01) if insertion else None, 0.01, None, None
    )


def test_tip_sensitivity_to_tensions_matches_finite_differences(catheter, rng):
    """Tension columns of the tip Jacobian against central differences of the statics."""
    prediction = PRBPrediction(catheter, 20, _layout(4))
    solver = StaticsSolver(catheter.discretize(20))
    for _ in range(3):
        u = rng.uniform(0.0, 0.15, 4)
        lin = prediction.linearize(u)
        h = 1e-5  # [N]: central differences, truncation ~h^2 far below the tolerance
        for j in range(4):
            du = np.zeros(4)
            du[j] = h
            plus = solver.solve(u + du).tip_position
            minus = solver.solve(u - du).tip_position
            numeric = (plus - minus) / (2 * h)
            assert np.allclose(lin.tip_jacobian[:, j], numeric, rtol=1e-4, atol=1e-7), j


def test_contact_compliance_matches_finite_differences(catheter):
    """Contact stiffness: the inverse of the tip's compliance under tip forces (statics)."""
    prediction = PRBPrediction(catheter, 20, _layout(4))
    u = np.array([0.1, 0.0, 0.03, 0.0])
    e = np.array([-0.8, 0.0, -0.6])
    force = 0.05 * e
    length = catheter.length
    solver = StaticsSolver(catheter.discretize(20))
    h = 1e-5  # [N]
    columns = []
    for axis in np.eye(3):
        plus = solver.solve(u, [PointLoad(length, force=force + h * axis)]).tip_position
        minus = solver.solve(u, [PointLoad(length, force=force - h * axis)]).tip_position
        columns.append((plus - minus) / (2 * h))
    compliance = np.column_stack(columns)
    stick = prediction.linearize(u, length, force, e, stick=True).contact
    assert np.allclose(stick.force_per_wall, np.linalg.solve(compliance, e), rtol=1e-4)
    slide = prediction.linearize(u, length, force, e, stick=False).contact
    assert slide.normal_per_wall == pytest.approx(1.0 / (e @ compliance @ e), rel=1e-4)
    # The tip held on the wall does not move with the inputs (stick).
    assert np.allclose(
        prediction.linearize(u, length, force, e).contact_tip_jacobian(), 0.0, atol=1e-9
    )


def _held_tip(solver, tensions, arc_length, force, wall):
    """Tip with a load at ``arc_length`` whose normal part keeps that point on ``wall``.

    ``wall`` is (point, unit normal): the normal force is found by secant iterations on the
    statics (an independent route from the controller's constrained tangent).
    """
    point, normal = wall

    def gap(extra):
        loads = [PointLoad(arc_length, force=force + extra * normal)]
        eq = solver.solve(tensions, loads)
        return float(normal @ (eq.positions([arc_length])[0] - point)), eq

    a, b = 0.0, 1e-3  # [N]
    ga, gb = gap(a)[0], gap(b)[0]
    for _ in range(8):
        a, b, ga = b, b - gb * (b - a) / (gb - ga), gb
        gb, eq = gap(b)
        if abs(gb) < 1e-13:  # [m]
            break
    return eq.tip_position, b


def test_body_contact_holds_its_wall_against_finite_differences(catheter):
    """A body contact in the prediction: tip Jacobian with the contact point kept on its wall.

    Reference: the statics re-solved at perturbed tensions with the contact's normal force
    adjusted until the point is back on the wall (sliding freely along it).
    """
    prediction = PRBPrediction(catheter, 20, _layout(4))
    solver = StaticsSolver(catheter.discretize(20))
    u = np.array([0.3, 0.0, 0.05, 0.0])
    s_body = 0.03  # [m]
    force = np.array([-0.05, 0.01, 0.0])  # [N] on the catheter, toward -x
    normal = force / np.linalg.norm(force)
    lin = prediction.linearize(u, body_arc_lengths=[s_body], body_forces=[force])
    assert lin.body is not None
    point = solver.solve(u, [PointLoad(s_body, force=force)]).positions([s_body])[0]
    free = prediction.linearize(u, s_body, force, normal).tip_jacobian  # as a load only
    h = 1e-4  # [N]: central differences; the secant closes the gap to 1e-13 m
    for j in (0, 2):
        du = np.zeros(4)
        du[j] = h
        plus, lambda_plus = _held_tip(solver, u + du, s_body, force, (point, normal))
        minus, lambda_minus = _held_tip(solver, u - du, s_body, force, (point, normal))
        numeric = (plus - minus) / (2 * h)
        # The normal force's response to the tension.
        dlambda = (lambda_plus - lambda_minus) / (2 * h)
        assert lin.body.gradient[0, j] == pytest.approx(dlambda, rel=1e-3, abs=1e-6), j
        column = lin.tip_jacobian[:, j]
        assert np.allclose(column, numeric, rtol=1e-3, atol=1e-3 * np.linalg.norm(numeric)), j
        # The constraint matters: the free response differs by far more than the tolerance.
        assert np.linalg.norm(free[:, j] - numeric) > 0.1 * np.linalg.norm(numeric), j


def test_insertion_sensitivity_matches_a_longer_catheter(catheter):
    """Constant curvature: inserting 1 mm moves the tip like a 1 mm longer free arc.

    The simulator, an independent implementation of insertion, gives the reference.
    """
    prediction = PRBPrediction(catheter, 50, _layout(4, insertion=True))
    u = np.array([0.1, 0.0, 0.0, 0.0, 0.0])
    lin = prediction.linearize(u)
    simulator = ContactSimulator(catheter, Environment([]), 50, insertion_range=(-1e-3, 1e-3))
    plus = simulator.solve(u[:4], insertion=1e-3).equilibrium.tip_position
    minus = simulator.solve(u[:4], insertion=-1e-3).equilibrium.tip_position
    numeric = (plus - minus) / 2e-3
    # The simulator's chain has other joints (the exit cuts a link): 1 % of the column.
    assert np.allclose(lin.tip_jacobian[:, 4], numeric, atol=1e-2 * np.linalg.norm(numeric))


def test_bench_calibration_finds_the_plants_stiffness_and_channel_friction():
    # The loops' plant (20 % stiffer, channel friction 0.1 the controller is not told) on
    # the bench: weights give the stiffness, tendon pulls the friction (200-link trials,
    # 0.1 mm tracker noise, the fit on 30 links).
    nominal = presets.back2016()
    plant = plant_catheter(nominal, PlantDifferences())
    told = controller_catheter(nominal)
    for seed in range(2):
        rng = np.random.default_rng(seed)
        fitted = calibrate_catheter(plant, told, rng, friction=True)
        ratio = fitted.sections[0].bending_stiffness / plant.sections[0].bending_stiffness
        assert abs(ratio - 1.0) < 0.01, ratio
        friction = [t.friction_coefficient for t in fitted.tendons]
        assert np.allclose(friction, 0.1, atol=0.02), friction
        stiffness_only = calibrate_catheter(plant, told, np.random.default_rng(seed))
        assert all(t.friction_coefficient == 0.0 for t in stiffness_only.tendons)


def test_the_vessel_set_up_refuses_friction_without_the_stiffness_fit():
    from observer.control import setups

    with pytest.raises(ValueError, match="calibrate=True"):
        setups.vessel_navigation(duration=0.01, calibrate_friction=True)
    setup = setups.vessel_navigation(duration=0.01, calibrate=True, calibrate_friction=True)
    friction = [t.friction_coefficient for t in setup.observer.catheter.tendons]
    assert np.allclose(friction, 0.1, atol=0.02), friction


# ------------------------------------------------------------------------------ closed loop
def _free_space_loop(catheter, reference, steps, **options):
    nominal = presets.back2016()
    differences = PlantDifferences(links_factor=2, stiffness_factor=0.8)
    simulator = ContactSimulator(
        plant_catheter(nominal, differences), Environment([]), 40, insertion_range=(-5e-3, 5e-3)
    )
    settings = dict(
        n_links=20,
        horizon=10,
        dt=0.01,
        insertion_bounds=(-5e-3, 5e-3),
        delay=differences.delay,
        qp_solver="daqp",
    )
    settings.update(options)
    mpc = SteeringMPC(catheter, **settings)
    result = run_closed_loop(simulator, mpc, reference, steps, differences=differences)
    return mpc, result


def _check_constraints(mpc, result):
    layout = mpc.layout
    inputs = np.column_stack([result.commands[:, : layout.n_tendons], result.commands[:, -2]])
    assert np.all(inputs >= layout.lower - 1e-9) and np.all(inputs <= layout.upper + 1e-9)
    moves = np.abs(np.diff(inputs, axis=0))
    assert np.all(moves <= layout.rate * mpc.dt * (1 + 1e-6) + 1e-12), np.max(
        moves / (layout.rate * mpc.dt)
    )


def test_free_space_step_converges_without_co_contraction(catheter):
    goal = np.array([3e-3, -2e-3, 0.0555])
    mpc, result = _free_space_loop(catheter, Reference(position=lambda t: goal), 60)
    errors = result.tip_errors()
    # Plant 20 % softer, channel friction, noise 0.1 mm: the offset is removed by feedback.
    assert np.sqrt(np.mean(errors[-20:] ** 2)) < 0.15e-3, errors[-20:]
    _check_constraints(mpc, result)
    tensions = result.commands[:, :4]
    assert np.max(np.minimum(tensions[:, 0], tensions[:, 1])) < 1e-6  # antagonists: one slack
    assert np.max(np.minimum(tensions[:, 2], tensions[:, 3])) < 1e-6


def test_out_of_reach_target_gives_status_and_safe_command(catheter):
    far = np.array([0.04, 0.0, 0.03])  # beyond 0.2 N of tension and 1 mm of insertion
    mpc, result = _free_space_loop(
        catheter,
        Reference(position=lambda t: far),
        40,
        tension_bounds=(0.0, 0.2),
        insertion_bounds=(-1e-3, 1e-3),
    )
    assert result.statuses[-1] == ControlStatus.OUT_OF_REACH, result.statuses[-5:]
    _check_constraints(mpc, result)
    assert result.commands[-1, 0] == pytest.approx(0.2)  # the closest it can get


# ------------------------------------------------------------------------------ force
def _contact_estimate(position, force, arc_length):
    from observer import Contact, ContactEstimate, EstimateStatus

    contact = Contact(arc_length, np.asarray(position), np.asarray(force), 1e-6 * np.eye(3), 1e-4)
    return ContactEstimate(EstimateStatus.OK, [contact], np.zeros(3), np.zeros(2), 0.0, 10, 1, 0.0)


def test_force_beyond_the_limit_gives_status_and_safe_prediction():
    from models import presets as p

    catheter = controller_catheter(p.yaftian())
    mpc = SteeringMPC(
        catheter,
        n_links=20,
        horizon=10,
        tension_bounds=(0.0, 1.5),
        insertion_bounds=(-0.01, 0.01),
        insertion_rate=0.08,
        force_limit=0.4,
        qp_solver="daqp",
    )
    normal = np.array([-0.5, 0.0, -np.sqrt(3) / 2])
    eq = StaticsSolver(catheter.discretize(20)).solve([1.0, 0.0])
    tip = eq.tip_position
    shape = ShapeMeasurement(
        arc_lengths=[0.02, 0.04], positions=[eq.positions([0.02])[0], tip], position_std=1e-4
    )
    estimate = _contact_estimate(tip, 0.1 * normal, catheter.length)
    for _ in range(5):
        command = mpc.step(
            [1.0, 0.0], shape, target=TipTarget(force=0.8 * normal), estimate=estimate
        )
        assert command.status == ControlStatus.FORCE_LIMITED, command.message
        predicted = command.predicted_contact_forces @ normal
        assert np.all(predicted <= 0.4 + 1e-6), predicted  # never planned above the limit
        assert predicted[-1] > 0.3  # but as close to the target as it may go


def test_a_force_target_without_contact_approaches():
    from models import presets as p

    catheter = controller_catheter(p.yaftian())
    mpc = SteeringMPC(catheter, n_links=20, insertion_bounds=(-0.01, 0.01), qp_solver="daqp")
    tip = [0.0, 0.0, 0.04]
    normal = np.array([0.0, 0.0, -1.0])  # a wall ahead of the straight tip
    command = mpc.step([0.0, 0.0], _shape_at(tip), target=TipTarget(force=0.2 * normal))
    assert command.status == ControlStatus.APPROACHING
    assert command.insertion > 0.0  # advances toward the wall, at most the approach speed
    assert command.insertion <= mpc.approach_speed * mpc.dt * (mpc.horizon + 1)


def _shape_at(tip):
    return ShapeMeasurement(
        arc_lengths=[0.02, 0.04], positions=[[0, 0, 0.02], tip], position_std=1e-4
    )


def test_force_regulation_short_run_keeps_every_constraint():
    """A short closed loop on the moving wall (coarser plant for speed): limits hold."""
    from observer.control import setups

    setup = setups.force_regulation(
        duration=0.6, differences=PlantDifferences(links_factor=1), n_links=20
    )
    result = setup.run()
    assert np.all(result.max_contact_forces <= 0.4), result.max_contact_forces.max()
    _check_constraints(setup.controller, result)
    true = result.true_forces @ setup.normal
    assert np.all(true[10:] > 0.05), "the tip stays on the wall"


@pytest.mark.slow
def test_square_tracking_meets_the_issue():
    """10 mm square in 10 s at 100 Hz, plant 4x links, +20 % stiffness: RMSE <= 0.3 mm."""
    from observer.control import setups

    result = setups.tip_tracking("square").run()
    errors = result.tip_errors()[result.times >= 1.0]
    assert np.sqrt(np.mean(errors**2)) <= 0.3e-3 and errors.max() <= 1e-3


@pytest.mark.slow
def test_force_regulation_meets_the_issue():
    """0.2 N on the wall moving 5 mm at 1 Hz: RMSE <= 0.02 N, never above 0.4 N."""
    from observer.control import setups

    setup = setups.force_regulation(duration=3.0)
    result = setup.run()
    true = result.true_forces @ setup.normal
    counted = result.times >= setup.settle_time
    assert np.sqrt(np.mean((true[counted] - 0.2) ** 2)) <= 0.02
    assert result.max_contact_forces.max() <= 0.4


@pytest.mark.slow
def test_vessel_navigation_meets_the_issue():
    """Through the curved vessel with body contacts: tip RMSE <= 0.5 mm, forces <= 0.4 N.

    The whole run (7 s: the straight part and 30 mm, 143 degrees, of the arc) against the
    finer plant, contacts from the observer, linearized about the measured shape; every
    constraint in every step, and no plant failure. The force is the plant's largest patch
    (neighbouring samples summed), noise seed 0 (0.390 N: the limit holds by 10 mN, with
    the set-up's margin and backoff, docs/control.md).
    """
    from observer.control import setups

    setup = setups.vessel_navigation(duration=7.0)
    used = []
    step = setup.controller.step

    def counted_step(*args, **kwargs):
        command = step(*args, **kwargs)
        body = setup.controller.last_linearization.body
        used.append(0 if body is None else len(body.normals))
        return command

    setup.controller.step = counted_step
    result = setup.run()
    assert result.completed, result.plant_failure
    errors = result.tip_errors()[result.times >= setup.settle_time]
    assert np.sqrt(np.mean(errors**2)) <= 0.5e-3, np.sqrt(np.mean(errors**2))
    assert result.max_contact_forces.max() <= 0.4, result.max_contact_forces.max()
    _check_constraints(setup.controller, result)
    assert np.count_nonzero(used) > 50, "the body contacts entered the prediction"


def _installed_solvers():
    import qpsolvers

    return [s for s in ("osqp", "daqp", "proxqp") if s in qpsolvers.available_solvers]


@pytest.mark.parametrize("solver", _installed_solvers())
def test_backends_agree_on_the_command(catheter, solver):
    """The horizon QP is convex: every backend gives the same command (OSQP to its tolerance)."""
    goal = TipTarget(position=[4e-3, 1e-3, 0.0553])
    shape = _shape(STRAIGHT_TIP)
    settings = dict(n_links=20, horizon=10, insertion_bounds=(-5e-3, 5e-3))
    reference = SteeringMPC(catheter, qp_solver="daqp", **settings)
    other = SteeringMPC(catheter, qp_solver=solver, **settings)
    for _ in range(3):
        a = reference.step(np.zeros(4), shape, target=goal)
        b = other.step(np.zeros(4), shape, target=goal)
        assert b.status == ControlStatus.OK, (solver, b.message)
        assert np.allclose(a.tensions, b.tensions, atol=1e-4), (solver, a.tensions, b.tensions)
        assert a.insertion == pytest.approx(b.insertion, abs=1e-6), solver


def test_roll_sensitivity_turns_the_tip_about_the_base_axis(catheter):
    """Roll column: the tip of the rolled shape, by central differences of the roll."""
    layout = ActuatorLayout.build(4, (0.0, 5.0), 20.0, None, 0.01, 1.0, None)
    prediction = PRBPrediction(catheter, 20, layout)
    u = np.array([0.1, 0.0, 0.04, 0.0, 0.3])
    lin = prediction.linearize(u)
    h = 1e-6  # [rad]
    plus = prediction.linearize(u + [0, 0, 0, 0, h]).tip
    minus = prediction.linearize(u - [0, 0, 0, 0, h]).tip
    assert np.allclose(lin.tip_jacobian[:, 4], (plus - minus) / (2 * h), atol=1e-8)


def test_a_failed_model_holds_the_last_command(catheter, monkeypatch):
    from models import ConvergenceError

    mpc = SteeringMPC(catheter, n_links=10, horizon=5, qp_solver="daqp")
    target = TipTarget(position=[2e-3, 0.0, 0.0555])
    first = mpc.step(np.zeros(4), _shape(STRAIGHT_TIP), target=target)

    def fail(*args, **kwargs):
        raise ConvergenceError("no equilibrium", residual=1.0, iterations=50)

    monkeypatch.setattr(mpc.model, "linearize", fail)
    held = mpc.step(np.zeros(4), _shape(STRAIGHT_TIP), target=target)
    assert held.status == ControlStatus.MODEL_FAILED and "no equilibrium" in held.message
    assert np.array_equal(held.tensions, first.tensions)


def _estimate(contacts):
    from observer import ContactEstimate, EstimateStatus

    return ContactEstimate(
        status=EstimateStatus.OK,
        contacts=contacts,
        q=np.zeros(1),
        tensions=np.zeros(4),
        residual=0.0,
        dof=1,
        iterations=1,
        solve_time=0.0,
    )


def test_every_reported_contact_enters_the_prediction(catheter):
    """The distal contact with its force response, each other one as a body load held."""
    from observer import Contact

    def contact(s, force):
        return Contact(s, np.array([0.0, 0.0, s]), np.array(force), np.eye(3) * 1e-6, 1e-4)

    distal = contact(0.05, [-0.05, 0.0, 0.0])
    body = [contact(0.02, [0.03, 0.0, 0.0]), contact(0.03, [0.0, 0.02, 0.0])]
    noise = contact(0.01, [1e-3, 0.0, 0.0])  # below the body-force floor: no wall to hold
    target = TipTarget(position=[1e-3, 0.0, 0.0555])
    mpc = SteeringMPC(catheter, n_links=20, horizon=5, qp_solver="daqp")
    command = mpc.step(
        np.zeros(4), _shape(STRAIGHT_TIP), target=target, estimate=_estimate([*body, distal, noise])
    )
    assert command.status == ControlStatus.OK, command.message
    lin = mpc.last_linearization
    assert lin.contact is not None and np.allclose(lin.contact.direction, [-1.0, 0.0, 0.0])
    assert lin.body is not None and np.allclose(lin.body.forces, [c.force for c in body])
    # Held walls change what the inputs do to the tip (against the same loads, not held).
    free = PRBPrediction(catheter, 20, mpc.layout).linearize(
        mpc.layout.clip(np.zeros(4)), 0.05, distal.force, [-1.0, 0.0, 0.0], stick=False
    )
    assert not np.allclose(lin.tip_jacobian, free.tip_jacobian, rtol=0.05)
    ablation = SteeringMPC(catheter, n_links=20, horizon=5, qp_solver="daqp", body_contacts=False)
    ablation.step(np.zeros(4), _shape(STRAIGHT_TIP), target=target, estimate=_estimate([distal]))
    assert ablation.last_linearization.body is None


class _FailingPlant:
    """A plant whose ``fail_at``-th solve does not converge (the rest is the real one)."""

    def __init__(self, simulator, fail_at):
        self.simulator, self.fail_at, self.calls = simulator, fail_at, 0

    def __getattr__(self, name):
        return getattr(self.simulator, name)

    def solve(self, *args, **kwargs):
        from models import ConvergenceError

        self.calls += 1
        if self.calls > self.fail_at:
            raise ConvergenceError("iteration limit reached", residual=1.0, iterations=60)
        return self.simulator.solve(*args, **kwargs)


def test_a_failed_plant_step_ends_the_run_and_is_reported(catheter):
    """The loop stops at the failed plant step and says so; the steps before it are kept."""
    simulator = ContactSimulator(catheter, Environment([]), 20)
    mpc = SteeringMPC(catheter, n_links=20, horizon=5, qp_solver="daqp")
    reference = Reference(position=lambda t: np.array([1e-3, 0.0, 0.0555]))
    result = run_closed_loop(_FailingPlant(simulator, 4), mpc, reference, 10)
    failure = result.plant_failure
    assert not result.completed and failure is not None
    assert failure.step == 4 and "iteration limit" in failure.message
    assert len(result.times) == 4 and len(result.statuses) == 4
    assert failure.time == pytest.approx(0.04)
    complete = run_closed_loop(simulator, mpc, reference, 3)
    assert complete.completed and len(complete.times) == 3


def test_body_contact_forces_are_bounded_in_the_plan(catheter):
    """A body contact's predicted force stays below the limit (less the margin) in the plan.

    The target presses the body on its wall: without a limit the same plan exceeds it.
    """
    from observer import Contact

    body = Contact(
        0.03, np.array([0.0, 0.0, 0.03]), np.array([0.3, 0.0, 0.0]), 1e-6 * np.eye(3), 1e-4
    )
    tip = Contact(
        0.05, np.array([0.0, 0.0, 0.05]), np.array([0.0, 0.02, 0.0]), 1e-6 * np.eye(3), 1e-4
    )
    target = TipTarget(position=[-15e-3, 0.0, 0.05])  # toward the wall: presses the body on it
    peaks, statuses = {}, {}
    for limit, margin in ((0.4, 0.0), (0.4, 0.1), (np.inf, 0.0)):
        mpc = SteeringMPC(
            catheter,
            n_links=20,
            horizon=10,
            qp_solver="daqp",
            force_limit=limit,
            force_margin=margin,
        )
        for _ in range(3):
            command = mpc.step(
                np.zeros(4), _shape(STRAIGHT_TIP), target=target, estimate=_estimate([body, tip])
            )
        lin = mpc.last_linearization
        assert lin.body is not None and len(lin.body.normals) == 1
        u_meas = mpc.layout.clip(np.zeros(4))
        start = float(np.linalg.norm(body.force)) + lin.body.gradient @ (lin.inputs - u_meas)
        predicted = start + (command.inputs_trajectory - lin.inputs) @ lin.body.gradient.T
        peaks[limit, margin] = float(predicted.max())
        statuses[limit, margin] = command.status
    assert 0.39 <= peaks[0.4, 0.0] <= 0.4 + 1e-6, peaks
    assert 0.29 <= peaks[0.4, 0.1] <= 0.3 + 1e-6, peaks  # the margin held in reserve
    assert peaks[np.inf, 0.0] > 0.45, f"the target must press the body beyond the limit: {peaks}"
    # Held back by the body's bound, the tip falls short of the target, and says so. Without a
    # limit the wall and the tendons' bounds hold it: only a pushing tendon would go on.
    assert statuses[0.4, 0.0] == ControlStatus.FORCE_LIMITED, statuses
    assert statuses[0.4, 0.1] == ControlStatus.FORCE_LIMITED, statuses
    assert statuses[np.inf, 0.0] == ControlStatus.OUT_OF_REACH, statuses


def test_the_backoff_keeps_a_scattering_body_force_further_below_the_limit(catheter):
    """With ``force_backoff`` the bound of a body contact is lowered by its track's scatter."""
    from observer import Contact
    from observer.control import ContactSmoothing

    def frame(k):
        swing = 0.3 + (0.04 if k % 2 else -0.04)  # [N]: the body's force moves by +-40 mN
        body = Contact(
            0.03, np.array([0.0, 0.0, 0.03]), np.array([swing, 0.0, 0.0]), 1e-6 * np.eye(3), 1e-4
        )
        tip = Contact(
            0.05, np.array([0.0, 0.0, 0.05]), np.array([0.0, 0.05, 0.0]), 1e-6 * np.eye(3), 1e-4
        )
        return _estimate([body, tip])

    target = TipTarget(position=[-15e-3, 0.0, 0.05])  # presses the body on its wall
    peaks, scatters = {}, {}
    for backoff in (0.0, 2.0):
        mpc = SteeringMPC(
            catheter,
            n_links=20,
            horizon=10,
            qp_solver="daqp",
            force_limit=0.4,
            force_backoff=backoff,
            contact_smoothing=ContactSmoothing(),
        )
        for k in range(60):  # the track reaches the force and measures its scatter
            command = mpc.step(np.zeros(4), _shape(STRAIGHT_TIP), target=target, estimate=frame(k))
        lin = mpc.last_linearization
        assert lin.body is not None and len(lin.body.normals) == 1
        tracked = float(lin.body.forces[0] @ lin.body.normals[0])
        u_meas = mpc.layout.clip(np.zeros(4))
        start = tracked + lin.body.gradient @ (lin.inputs - u_meas)
        predicted = start + (command.inputs_trajectory - lin.inputs) @ lin.body.gradient.T
        peaks[backoff] = float(predicted.max())
        scatters[backoff] = float(mpc._body_scatter[0])  # noqa: SLF001
    # The +-40 mN swing, measured (and what is left of the track's rise from zero).
    assert 0.035 < scatters[2.0] < 0.06, scatters
    assert 0.39 <= peaks[0.0] <= 0.4 + 1e-6, peaks
    bound = 0.4 - 2.0 * scatters[2.0]
    assert bound - 0.01 <= peaks[2.0] <= bound + 1e-6, (peaks, bound)


def test_a_distal_contact_below_the_noise_floor_is_not_held(catheter):
    """Under a position target a distal contact of a few millinewtons is noise: no wall held."""
    from observer import Contact

    def contact(force):
        return Contact(0.05, np.array([0.0, 0.0, 0.05]), np.array(force), 1e-6 * np.eye(3), 1e-4)

    target = TipTarget(position=[1e-3, 0.0, 0.0555])
    mpc = SteeringMPC(catheter, n_links=20, horizon=5, qp_solver="daqp")
    mpc.step(
        np.zeros(4),
        _shape(STRAIGHT_TIP),
        target=target,
        estimate=_estimate([contact([3e-3, 0, 0])]),
    )
    assert mpc.last_linearization.contact is None
    mpc.step(
        np.zeros(4),
        _shape(STRAIGHT_TIP),
        target=target,
        estimate=_estimate([contact([0.03, 0, 0])]),
    )
    assert mpc.last_linearization.contact is not None


@pytest.mark.slow
def test_vessel_navigation_mpc_beats_the_resolved_rate_baseline():
    """The same vessel, feedback and contact filter for both: the MPC's tip RMSE is lower."""
    from observer.control import setups

    rmse = {}
    for kind in setups.CONTROLLERS:
        setup = setups.vessel_navigation(kind, duration=7.0)
        result = setup.run()
        assert result.completed, (kind, result.plant_failure)
        errors = result.tip_errors()[result.times >= setup.settle_time]
        rmse[kind] = float(np.sqrt(np.mean(errors**2)))
    assert rmse["mpc"] < rmse["jacobian"], rmse


@pytest.mark.slow
@pytest.mark.parametrize("calibrated", [True, False])
def test_vessel_model_tip_follows_the_plant_along_the_arch(calibrated):
    """Linearized about the measured shape, the model's tip stays at the plant's in the arch.

    The model's tip at the measured inputs (the linearization's tip, first order to the
    measured inputs) against the measured tip, 3-7 s (the body on the wall, up to 143
    degrees into the arc): with the tension gains within 2 mm (median; what one gain per
    tendon leaves of the channel friction's distribution and of the contacts' errors); at the
    commanded inputs the model's tip is 13-19 mm from the plant's (5-6 s), so more than 5 mm.
    """
    from observer.control import setups, tip_measurement

    options = {} if calibrated else {"tension_calibration": None}
    setup = setups.vessel_navigation(duration=7.0, **options)
    mpc = setup.controller
    misses = []
    step = mpc.step

    def recorded_step(tensions, shape, insertion=0.0, roll=0.0, target=None, estimate=None):
        command = step(tensions, shape, insertion, roll, target, estimate)
        lin = mpc.last_linearization
        u = mpc.layout.stack(tensions, insertion, roll)
        model = lin.tip + lin.contact_tip_jacobian() @ (u - lin.inputs)
        misses.append(float(np.linalg.norm(model - tip_measurement(shape))))
        return command

    mpc.step = recorded_step
    result = setup.run()
    assert result.completed, result.plant_failure
    in_arch = np.median(np.array(misses)[result.times >= 3.0])
    if calibrated:
        assert in_arch < 2e-3, in_arch
    else:
        assert in_arch > 5e-3, in_arch


def test_a_contact_spread_over_neighbouring_points_counts_as_one_patch():
    """The plant's fine chain splits a body contact over sample points 0.3 mm apart."""
    from models.simulation_state import SimulatedContact

    def contact(s, force, obstacle=0):
        f = np.array([force, 0.0, 0.0])
        return SimulatedContact(s, np.zeros(3), f, np.array([1.0, 0, 0]), 0.0, False, obstacle)

    spread = [contact(0.0298, 0.18), contact(0.0295, 0.18), contact(0.0440, 0.05)]
    assert sorted(patch_forces(spread)) == pytest.approx([0.05, 0.36])
    # Apart by more than a patch, or on two obstacles: separate contacts.
    assert sorted(patch_forces([contact(0.029, 0.2), contact(0.031, 0.2)])) == [0.2, 0.2]
    assert patch_forces([contact(0.03, 0.2, 0), contact(0.0302, 0.2, 1)]) == [0.2, 0.2]
