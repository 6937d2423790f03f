"""The NLP variant of the steering MPC against the QP one and against the plant's statics."""

from __future__ import annotations

import numpy as np
import pytest

from models import ContactSimulator, Environment, PointLoad, StaticsSolver, presets
from observer import (
    Contact,
    ContactEstimate,
    ControlStatus,
    EstimateStatus,
    InputError,
    ShapeMeasurement,
    SteeringMPC,
    TipTarget,
)
from observer.control.loop import (
    PlantDifferences,
    Reference,
    controller_catheter,
    plant_catheter,
    run_closed_loop,
)

LINKS = 20
#: Large enough that one step may move a tension by 1 N: the large move fits in the horizon.
SETTINGS = dict(n_links=LINKS, horizon=10, dt=0.01, tension_rate=100.0, qp_solver="daqp")


@pytest.fixture(scope="module")
def catheter():
    return controller_catheter(presets.back2016())


@pytest.fixture(scope="module")
def controllers(catheter):
    """A QP and an NLP controller of the same settings (the NLP built once for the module)."""
    return SteeringMPC(catheter, **SETTINGS), SteeringMPC(catheter, prediction="nlp", **SETTINGS)


def _shape(catheter, tip):
    return ShapeMeasurement(
        arc_lengths=[0.02, catheter.length], positions=[[0.0, 0.0, 0.02], tip], position_std=1e-4
    )


def _first_steps(controllers, *args, **kwargs):
    commands = []
    for mpc in controllers:
        mpc.reset()
        commands.append(mpc.step(*args, **kwargs))
    return commands


def test_free_space_small_moves_agree_with_the_qp(catheter, controllers, rng):
    solver = StaticsSolver(catheter.discretize(LINKS))
    for _ in range(3):
        u = np.zeros(4)
        u[[0, 2]] = rng.uniform(0.0, 0.3, 2)  # one tendon of each antagonistic pair
        tip = solver.solve(u).tip_position
        goal = tip + rng.uniform(-0.3e-3, 0.3e-3, 3) * [1.0, 1.0, 0.1]
        qp, nlp = _first_steps(
            controllers, u, _shape(catheter, tip), target=TipTarget(position=goal)
        )
        assert qp.status == nlp.status == ControlStatus.OK, (qp.message, nlp.message)
        # A 0.3 mm move: the linearization's error is second order, far below 2 mN.
        assert np.allclose(nlp.tensions, qp.tensions, atol=2e-3), (nlp.tensions, qp.tensions)
        assert np.allclose(
            nlp.predicted_tip_positions, qp.predicted_tip_positions, atol=5e-6
        )  # [m]: 2 % of the move


def test_small_moves_with_roll_and_insertion_agree_with_the_qp(catheter):
    """Roll turns the shape (nonlinear in the NLP), insertion is first order in both."""
    settings = dict(SETTINGS, roll_rate=2.0, insertion_bounds=(-5e-3, 5e-3))
    controllers = [SteeringMPC(catheter, prediction=p, **settings) for p in ("linear", "nlp")]
    u = np.array([0.3, 0.0, 0.1, 0.0])
    roll = 0.3  # [rad]
    c, s = np.cos(roll), np.sin(roll)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    tip = turn @ StaticsSolver(catheter.discretize(LINKS)).solve(u).tip_position
    goal = tip + np.array([0.2e-3, 0.3e-3, 0.05e-3])
    qp, nlp = _first_steps(
        controllers, u, _shape(catheter, tip), roll=roll, target=TipTarget(position=goal)
    )
    assert qp.status == nlp.status == ControlStatus.OK, (qp.message, nlp.message)
    assert np.allclose(nlp.tensions, qp.tensions, atol=2e-3), (nlp.tensions, qp.tensions)
    assert nlp.roll == pytest.approx(qp.roll, abs=1e-4)  # [rad]: 1 % of a full-rate step
    assert nlp.insertion == pytest.approx(qp.insertion, abs=1e-6)  # [m]: 1 % of a step
    assert np.allclose(nlp.predicted_tip_positions, qp.predicted_tip_positions, atol=5e-6)


def _touching(catheter, u, force):
    """The tip pressed by ``force`` (on the catheter) and the observer's estimate of it."""
    eq = StaticsSolver(catheter.discretize(LINKS)).solve(
        u, [PointLoad(catheter.length, force=force)]
    )
    tip = eq.tip_position
    contact = Contact(catheter.length, tip, force, 1e-6 * np.eye(3), 1e-4)
    estimate = ContactEstimate(
        EstimateStatus.OK, [contact], np.zeros(3), np.zeros(2), 0.0, 10, 1, 0.0
    )
    return tip, estimate


@pytest.mark.slow  # the contact NLP takes ~7 s of CPU to build
def test_near_contact_small_moves_agree_with_the_qp(catheter, controllers):
    u = np.array([0.3, 0.0, 0.0, 0.0])
    free = StaticsSolver(catheter.discretize(LINKS)).solve(u).tip_position
    normal = -np.array([free[0], free[1], 0.0]) / np.hypot(free[0], free[1])  # wall to tip
    tip, estimate = _touching(catheter, u, 0.05 * normal)
    along_wall = np.cross(normal, [0.0, 0.0, 1.0])
    targets = [TipTarget(force=0.06 * normal), TipTarget(position=tip + 0.2e-3 * along_wall)]
    for target in targets:
        qp, nlp = _first_steps(
            controllers, u, _shape(catheter, tip), target=target, estimate=estimate
        )
        assert qp.status == nlp.status == ControlStatus.OK, (qp.message, nlp.message)
        assert np.allclose(nlp.tensions, qp.tensions, atol=2e-3), (nlp.tensions, qp.tensions)
        force_qp = qp.predicted_contact_forces @ normal
        force_nlp = nlp.predicted_contact_forces @ normal
        assert np.allclose(force_nlp, force_qp, atol=1e-3), (force_nlp, force_qp)  # [N]


def test_nlp_predicts_a_large_move_better_than_the_qp(catheter, controllers):
    """A 10 mm move from straight: both predictions against a 4x finer chain's statics."""
    plant = StaticsSolver(catheter.discretize(4 * LINKS))
    u = np.zeros(4)
    tip = plant.solve(u).tip_position
    goal = tip + np.array([10e-3, 0.0, -1.5e-3])
    errors = {}
    for mpc in controllers:
        mpc.reset()
        command = mpc.step(u, _shape(catheter, tip), target=TipTarget(position=goal))
        # The QP's straight linearization cannot lower the tip: it may call the goal out of reach.
        assert command.status in (ControlStatus.OK, ControlStatus.OUT_OF_REACH), command.message
        trajectory = np.maximum(command.inputs_trajectory, 0.0)  # the QP: -1e-28 N
        truth = np.array([plant.solve(v).tip_position for v in trajectory])
        errors[mpc.nlp is not None] = np.linalg.norm(
            command.predicted_tip_positions - truth, axis=1
        )
    qp, nlp = errors[False], errors[True]
    assert np.max(qp) > 1e-3, qp  # the linearization at straight is far off at the end
    # The NLP's remaining error is the chain's discretization (20 links against 80).
    assert np.max(nlp) < 0.2 * np.max(qp), (nlp, qp)
    assert np.max(nlp) < 0.2e-3, nlp


def test_a_failed_ipopt_solve_is_a_status_not_a_command(catheter):
    mpc = SteeringMPC(catheter, prediction="nlp", nlp_options={"max_iter": 1}, **SETTINGS)
    u = np.array([0.1, 0.0, 0.0, 0.0])
    tip = StaticsSolver(catheter.discretize(LINKS)).solve(u).tip_position
    goal = tip + np.array([2e-3, 1e-3, 0.0])
    command = mpc.step(u, _shape(catheter, tip), target=TipTarget(position=goal))
    assert command.status == ControlStatus.SOLVER_FAILED
    assert "IPOPT" in command.message, command.message
    assert np.array_equal(command.tensions, u)  # the measured command held, no new motion
    assert np.allclose(command.predicted_tip_positions, tip)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"prediction": "quadratic"}, "prediction"),
        ({"prediction": "nlp", "stick": True}, "sliding"),
        ({"prediction": "nlp", "nlp_options": "fast"}, "IPOPT options"),
    ],
)
def test_bad_nlp_settings_are_refused(catheter, options, match):
    with pytest.raises(InputError, match=match):
        SteeringMPC(catheter, n_links=10, **options)


@pytest.mark.slow  # 60 closed-loop steps of the NLP: ~6 s of CPU
def test_closed_loop_with_the_nlp_follows_the_qp_loop(catheter):
    """A 13 mm step against a softer, finer plant with friction, noise and delay."""
    differences = PlantDifferences(links_factor=2, stiffness_factor=0.8)
    goal = StaticsSolver(catheter.discretize(LINKS)).solve([0.25, 0.0, 0.1, 0.0]).tip_position
    results = []
    for prediction in ("linear", "nlp"):
        plant = ContactSimulator(
            plant_catheter(presets.back2016(), differences), Environment([]), 40
        )
        mpc = SteeringMPC(
            catheter,
            n_links=LINKS,
            delay=differences.delay,
            prediction=prediction,
            qp_solver="daqp",
        )
        result = run_closed_loop(
            plant,
            mpc,
            Reference(position=lambda t: goal),
            60,
            differences=differences,
            rng=np.random.default_rng(0),
        )
        assert ControlStatus.SOLVER_FAILED not in result.statuses, prediction
        errors = result.tip_errors()
        # Noise 0.1 mm on the sensed tip: the offset to a 20 % softer plant removed by feedback.
        assert np.sqrt(np.mean(errors[-20:] ** 2)) < 0.15e-3, (prediction, errors[-20:])
        tensions = result.commands[:, :4]
        assert np.all(tensions >= -1e-9) and np.all(tensions <= 5.0 + 1e-9), prediction
        moves = np.abs(np.diff(tensions, axis=0))
        assert np.all(moves <= mpc.layout.rate[0] * mpc.dt * (1 + 1e-6) + 1e-9), prediction
        results.append(result)
    # The same noise: the two loops take nearly the same path (the tip moves ~1.3 mm a step
    # at first, where the predictions differ most), and the same one once settled.
    apart = np.linalg.norm(results[0].tips - results[1].tips, axis=1)
    assert np.max(apart) < 0.3e-3, apart
    assert np.max(apart[20:]) < 0.05e-3, apart
